"""Trunk pre-training: the rendered set, the pretext nets, trunk files that load into the EMs."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from ddg.em import EMConfig, build_model
from ddg.em._pretrain import (
    PretextNet,
    pretext_loss,
    pretrain_trunk,
    shipped_trunk,
    write_trunk,
)
from ddg.em._pretrain import _batch as pretext_batch
from ddg.em._pretrain_data import (
    PretrainSetConfig,
    camera_normals,
    load_manifest,
    load_pretext_arrays,
    read_chunks,
    render_pretrain_set,
    upright_pixels,
)
from ddg.errors import ConfigError, DdgError
from ddg.hands import load_hand

torch.set_num_threads(1)

TRAIN_ID, VAL_ID = "box_000", "bottle_003"


@pytest.fixture(scope="module")
def tiny_set(tmp_path_factory):
    """One train and one val object, one scene of 3 views each."""
    from ddg.objects import library_specs

    split = {s.object_id: s.split for s in library_specs()}
    assert (split[TRAIN_ID], split[VAL_ID]) == ("train", "val")
    root = tmp_path_factory.mktemp("pretrain") / "set"
    render_pretrain_set(root, PretrainSetConfig(n_views=3, object_ids=(TRAIN_ID, VAL_ID)), False)
    return root


def em_config(arch, preset="lite"):
    return EMConfig.for_hand(load_hand("dlr2"), arch=arch, preset=preset)


def test_rendered_views_have_the_em_image_shape_and_class(tiny_set):
    from ddg.objects import CLASSES

    m = load_manifest(tiny_set)
    assert m["images"]["train"] >= 1 and m["images"]["val"] >= 1
    for split, oid in (("train", TRAIN_ID), ("val", VAL_ID)):
        (c,) = list(read_chunks(tiny_set, split))
        n = len(c["view_ids"])
        assert c["images"].shape == (n, 224, 224, 3) and c["images"].dtype == np.float16
        assert np.isfinite(c["images"]).all()
        assert str(c["object_id"]) == oid
        assert int(c["class_index"]) == CLASSES.index(oid.rsplit("_", 1)[0])
        assert c["mask"].shape == (n, 224, 224) and c["mask"].any(axis=(1, 2)).all()


def test_images_are_the_upright_em_images_the_ems_are_given(tiny_set):
    from ddg.capture import capture_scene
    from ddg.objects import make_object
    from ddg.scene import scene_from_id
    from ddg.sensing import ddg_depth_png, em_image_from_ddg

    (name,) = [n for n, c in load_manifest(tiny_set)["chunks"].items() if c["split"] == "train"]
    (c,) = list(read_chunks(tiny_set, "train"))
    scene = scene_from_id(name)
    v = capture_scene(scene, make_object(scene.object_id), n_views=3).views[0]
    png_oriented = em_image_from_ddg(ddg_depth_png(v.frame), v.view.intrinsics)
    assert int(c["view_ids"][0]) == v.view_id
    assert np.allclose(c["images"][0], png_oriented[::-1, ::-1], atol=2e-3)


def test_normals_are_unit_on_the_object_and_face_the_camera(tiny_set):
    from ddg.sensing import CARMINE_1_09

    rr, cc = upright_pixels()
    rays = CARMINE_1_09.ray_directions()[np.ix_(rr, cc)]
    for split in ("train", "val"):
        (c,) = list(read_chunks(tiny_set, split))
        n = c["normals"].astype(np.float32) / 127.0
        on = c["mask"].astype(bool)
        length = np.linalg.norm(n, axis=-1)
        assert np.all(np.abs(length[on] - 1.0) < 0.02)
        assert np.all(n[~on] == 0)
        facing = np.einsum("bhwc,hwc->bhw", n, rays)
        assert np.all(facing[on] < 0)
        # The mask lies where the image shows the object: it is nearer than the table around it.
        depth = c["images"][..., 0].astype(np.float32)
        seen = on & (depth > 0)
        assert depth[seen].mean() < depth[~on & (depth > 0)].mean()


def test_camera_normals_of_a_table_seen_from_above_point_back_along_the_gaze():
    from ddg.sensing import DepthRenderer, View, look_at, table_mesh

    r = DepthRenderer([(table_mesh(), 0)])
    # A slanted view: the table's +z normal in camera coordinates is R^T (0, 0, 1).
    T = look_at((0.3, -0.2, 0.7), (0.0, 0.0, 0.0))
    view = View(T)
    n = camera_normals(r.hit_normals(view), view)
    hit = np.linalg.norm(n, axis=-1) > 0
    assert hit.mean() > 0.9
    expected = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    assert np.allclose(n[hit], expected, atol=1e-5)
    rows, cols = np.arange(0, 480, 7), np.arange(3, 640, 11)
    sub = camera_normals(r.hit_normals(view, rows, cols), view, rows, cols)
    assert np.allclose(sub, n[np.ix_(rows, cols)], atol=1e-6)


def test_rendering_again_resumes_without_rendering_anything(tiny_set):
    before = {p.name: p.stat().st_mtime_ns for p in (tiny_set / "chunks").iterdir()}
    config = PretrainSetConfig(n_views=3, object_ids=(TRAIN_ID, VAL_ID))
    m = render_pretrain_set(tiny_set, config, progress=False)
    after = {p.name: p.stat().st_mtime_ns for p in (tiny_set / "chunks").iterdir()}
    assert before == after and len(m["chunks"]) == 2


def test_test_objects_are_never_rendered_for_pretraining():
    from ddg.objects import library_specs

    test_id = next(s.object_id for s in library_specs() if s.split == "test")
    with pytest.raises(ConfigError, match="test objects"):
        PretrainSetConfig(object_ids=(test_id,)).specs()
    with pytest.raises(ConfigError, match="test"):
        PretrainSetConfig(splits=("train", "test"))
    assert all(s.split != "test" for s in PretrainSetConfig().specs())


def test_pretext_loss_decreases_on_a_tiny_batch(tiny_set):
    a = load_pretext_arrays(tiny_set, "train", 112)
    mean = torch.tensor(a.stats[0], dtype=torch.float32).view(1, 3, 1, 1)
    std = torch.tensor(a.stats[1], dtype=torch.float32).view(1, 3, 1, 1)
    torch.manual_seed(0)
    net = PretextNet("vgg16", "lite", dropout=0.0)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    x, y, fr, nt = pretext_batch(a, torch.arange(len(a)), mean, std)
    assert fr.shape == (len(a), 1, 7, 7) and nt.shape == (len(a), 3, 7, 7)
    losses = []
    for _ in range(15):
        loss, _ = pretext_loss(*net(x), y, fr, nt)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.7 * losses[0]


@pytest.mark.parametrize(
    ("arch", "ems"), [("vgg16", ("em1", "em2", "em3")), ("resnet50", ("em2",))]
)
def test_trunk_file_loads_into_the_ems_with_the_pretext_tensors(tmp_path, arch, ems):
    torch.manual_seed(1)
    net = PretextNet(arch, "lite")
    net.train()
    with torch.no_grad():
        net(torch.randn(4, 3, 112, 112))  # moves batch-norm statistics off their defaults
    path = tmp_path / f"{arch}.safetensors"
    write_trunk(path, net)
    models = {}
    for em in ems:
        if em == "em2" and arch == "vgg16":
            with pytest.raises(ConfigError, match="no tensors under 'conv1.'"):
                build_model(em_config(em), backbone_weights=path)
            continue
        models[em] = model = build_model(em_config(em), backbone_weights=path)
        for prefix, module in model._backbone_targets().items():
            for k, v in module.state_dict().items():
                assert torch.equal(v, net.trunk_state()[prefix + k]), prefix + k
    if arch == "vgg16":
        assert torch.equal(models["em1"].fc6.weight, net.classifier[0].weight)
        assert torch.equal(models["em1"].fc7.bias, net.classifier[3].bias)
        assert torch.equal(models["em3"].features[28].weight, net.features[28].weight)
    else:
        t, ref = models["em2"].trunk, net.trunk
        assert torch.equal(t.layer3[5].bn3.running_var, ref.layer3[5].bn3.running_var)
        assert not torch.equal(ref.bn1.running_mean, torch.zeros_like(ref.bn1.running_mean))


def test_writing_the_same_trunk_again_gives_the_same_bytes(tmp_path):
    net = PretextNet("resnet50", "lite")
    digests = set()
    for i in range(4):
        side = write_trunk(tmp_path / f"t{i}.safetensors", net)
        digests.add(side["weights_sha256"])
    assert len(digests) == 1


def test_pretrain_trunk_writes_a_trunk_with_a_matching_sidecar_and_resumes(tiny_set, tmp_path):
    out = tmp_path / "trunks" / "resnet50_lite.safetensors"
    work = tmp_path / "work"
    kw = dict(arch="resnet50", preset="lite", work_dir=work, batch_size=4, threads=1,
              progress=False)  # fmt: skip
    side = pretrain_trunk(tiny_set, out, epochs=1, max_steps=2, **kw)
    assert side["weights_sha256"] == hashlib.sha256(out.read_bytes()).hexdigest()
    assert (
        json.loads(out.with_suffix(".json").read_text())["weights_sha256"] == side["weights_sha256"]
    )
    state = load_file(str(out))
    assert set(state) == set(side["tensors"])
    assert {k.split(".")[0] for k in state} == {"conv1", "bn1", "layer1", "layer2", "layer3"}
    assert side["trained_on"]["objects"] == {"train": 1, "val": 1}
    assert side["trained_on"]["test_objects"] == 0
    v = side["val"]
    assert 0 <= v["class_accuracy"] <= 1 and 0 <= v["mask_iou"] <= 1
    assert 0 <= v["normal_error_deg"] <= 180
    model = build_model(em_config("em2"), backbone_weights=out)
    assert torch.equal(model.trunk.conv1.weight, state["conv1.weight"])
    # A second call with more epochs continues after the first.
    side2 = pretrain_trunk(tiny_set, out, epochs=2, max_steps=2, **kw)
    assert [h["epoch"] for h in side2["history"]] == [1, 2]
    assert side2["history"][0] == side["history"][0]
    with pytest.raises(ConfigError, match="other settings"):
        pretrain_trunk(tiny_set, out, epochs=3, max_steps=2, **{**kw, "seed": 5})


def test_a_paper_width_trunk_in_a_lite_em_is_the_clear_shape_error(tmp_path):
    path = tmp_path / "resnet50_paper.safetensors"
    write_trunk(path, PretextNet("resnet50", "paper"))
    with pytest.raises(ConfigError, match="paper-width weights need preset 'paper'"):
        build_model(em_config("em2"), backbone_weights=path)
    model = build_model(em_config("em2", "paper"), backbone_weights=path)
    assert model.trunk.layer3[0].conv2.weight.shape == (256, 256, 3, 3)


def test_paper_pretext_nets_have_torchvision_trunk_names_and_shapes():
    from torchvision.models import resnet50

    ref = {k: v.shape for k, v in resnet50(weights=None).state_dict().items()}
    net = PretextNet("resnet50", "paper")
    state = net.trunk_state()
    assert all(ref[k] == v.shape for k, v in state.items())
    logits, dense = net(torch.randn(1, 3, 224, 224))
    assert logits.shape == (1, 20) and dense.shape == (1, 4, 14, 14)


def test_shipped_trunks_load_into_the_lite_ems_and_match_their_sidecars():
    for arch, em in (("vgg16", "em1"), ("resnet50", "em2")):
        path = shipped_trunk(arch, "lite")
        side = json.loads(path.with_suffix(".json").read_text())
        assert side["weights_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert (side["arch"], side["preset"], side["image_size"]) == (arch, "lite", 112)
        assert side["trained_on"]["test_objects"] == 0
        build_model(em_config(em), backbone_weights=path)


def test_train_em_starts_em1_from_the_shipped_trunk_with_its_convs_frozen():
    from ddg.em import synthetic_source, train_em

    path = shipped_trunk("vgg16", "lite")
    state = load_file(str(path))
    src = synthetic_source(n_views=2, grasps_per_view=8, seed=0)
    r = train_em(EMConfig(arch="em1", preset="lite"), src, src, epochs=1, batch_size=16,
                 backbone_weights=path, progress=False)  # fmt: skip
    assert r.config.frozen_image_layers == 13
    assert torch.equal(r.model.features[0].weight, state["features.0.weight"])
    assert torch.equal(r.model.features[28].bias, state["features.28.bias"])


def test_shipped_trunk_names_what_is_missing():
    with pytest.raises(DdgError, match="no pre-trained vgg16 trunk for preset 'paper'"):
        shipped_trunk("vgg16", "paper")
    with pytest.raises(ConfigError, match="unknown trunk arch 'vgg19'"):
        shipped_trunk("vgg19", "lite")


def test_cli_bad_input_is_one_clear_error(tiny_set, tmp_path, capsys):
    from ddg.cli import main

    base = ["pretrain-trunk", "--data", str(tiny_set), "--n-views", "3"]
    assert main([*base, "--epochs", "0", "--out", str(tmp_path / "t.safetensors")]) == 2
    assert "epochs 0" in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "t.pt")]) == 2
    assert "t.pt" in capsys.readouterr().err
    (tmp_path / "store").mkdir()
    (tmp_path / "store" / "x").write_text("")
    assert main(["pretrain-trunk", "--data", str(tmp_path / "store")]) == 2
    assert "not a pre-training set" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["pretrain-trunk", "--help"])
    assert e.value.code == 0
