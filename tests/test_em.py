"""ddg.em: model shapes, frozen layers, training, balancing, inputs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ddg.em import (
    ARCHS,
    EMConfig,
    SampleTags,
    SamplingPolicy,
    build_model,
    grasp_vector,
    split_grasp_vector,
    synthetic_source,
    to_camera_frame,
    to_world_frame,
    train_em,
)
from ddg.errors import ConfigError
from ddg.geometry import pose_to_matrix, random_quaternions

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def tiny_source():
    return synthetic_source(n_views=4, grasps_per_view=8, seed=0)


@pytest.mark.parametrize("arch", ARCHS)
def test_lite_models_output_two_logits_and_cacheable_features(arch):
    m = build_model(EMConfig(arch=arch, preset="lite")).eval()
    x, g = torch.rand(3, 3, 224, 224), torch.rand(3, 280)
    with torch.no_grad():
        y = m(x, g)
        f = m.image_features(x[:1])
        y_cached = m.head(f, g)
    assert y.shape == (3, 2)
    assert y_cached.shape == (3, 2)


@pytest.mark.parametrize(
    ("arch", "feature_shape"), [("em1", (1, 1024)), ("em2", (1, 1024, 14, 14)), ("em3", (1, 512))]
)
def test_paper_models_match_published_shapes(arch, feature_shape):
    m = build_model(EMConfig(arch=arch, preset="paper")).eval()
    x = torch.rand(1, 3, 224, 224)
    with torch.no_grad():
        assert m(x, torch.rand(1, 280)).shape == (1, 2)
        assert tuple(m.image_features(x).shape) == feature_shape


def test_paper_vgg_and_resnet_parts_have_torchvision_parameter_names():
    from torchvision.models import resnet50, vgg16

    from ddg.em._backbones import ResNetTrunk, vgg_features

    ref = vgg16(weights=None).features.state_dict()
    ours = vgg_features(lambda c: c).state_dict()
    assert {k: v.shape for k, v in ref.items()} == {k: v.shape for k, v in ours.items()}
    ref = resnet50(weights=None).state_dict()
    ours = ResNetTrunk(lambda c: c).state_dict()
    assert all(ref[k].shape == v.shape for k, v in ours.items())


def test_em3_trajectory_branch_has_13_convs_of_kernel_3():
    m = build_model(EMConfig(arch="em3", preset="paper"))
    convs = [c for c in m.traj if isinstance(c, torch.nn.Conv1d)]
    assert len(convs) == 13 and all(c.kernel_size == (3,) for c in convs)
    assert [c.out_channels for c in convs][-1] == 512 and convs[0].in_channels == 27 + 10


def test_em2_final_stage_has_nine_convs():
    m = build_model(EMConfig(arch="em2", preset="lite"))
    convs = [c for c in m.layer4.modules() if isinstance(c, torch.nn.Conv2d)]
    assert len(convs) == 9 + 1  # 3 bottlenecks × 3 convs, plus the 1×1 projection shortcut


def test_model_rejects_wrong_grasp_length():
    m = build_model(EMConfig(arch="em1", preset="lite"))
    with pytest.raises(ConfigError, match="expected"):
        m(torch.rand(1, 3, 224, 224), torch.rand(1, 279))


def test_em1_frozen_convs_stay_frozen_after_a_training_step(tiny_source):
    cfg = EMConfig(arch="em1", preset="lite")
    m = build_model(cfg)
    before = {k: v.clone() for k, v in m.state_dict().items()}
    r = train_em(cfg, tiny_source, tiny_source, epochs=1, batch_size=16, model=m, progress=False)
    after = r.model.state_dict()
    frozen = set(r.model.frozen_parameters())
    assert len(frozen) == 26  # 13 conv layers × (weight, bias)
    assert all(k.startswith("features.") for k in frozen)
    for k in before:
        same = torch.equal(before[k], after[k])
        assert same == (k in frozen), k


def test_without_pretrained_weights_no_image_layer_is_frozen(tiny_source):
    cfg = EMConfig(arch="em1", preset="lite")
    assert cfg.frozen_image_layers == 13
    r = train_em(cfg, tiny_source, tiny_source, epochs=1, batch_size=16, progress=False)
    assert r.config.frozen_image_layers == 0 and r.model.frozen_parameters() == []


def test_tiny_em1_overfits_tiny_synthetic_set(tiny_source):
    cfg = EMConfig(arch="em1", preset="lite", dropout=0.0)
    r = train_em(
        cfg,
        tiny_source,
        tiny_source,
        epochs=12,
        batch_size=16,
        patience=20,
        policy=SamplingPolicy("none"),
        progress=False,
    )
    assert r.history[-1].train_accuracy >= 0.95
    assert r.history[r.best_epoch].val_accuracy >= 0.95
    assert r.config.norm.grasp_mean is not None


def test_training_is_deterministic_for_a_seed(tiny_source):
    cfg = EMConfig(arch="em2", preset="lite")
    kw = dict(epochs=1, batch_size=16, progress=False, seed=3)
    a = train_em(cfg, tiny_source, tiny_source, **kw)
    b = train_em(cfg, tiny_source, tiny_source, **kw)
    assert a.history == b.history
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_learning_rate_halves_every_five_epochs(tiny_source):
    r = train_em(
        EMConfig(arch="em1", preset="lite"),
        tiny_source,
        tiny_source,
        epochs=6,
        batch_size=32,
        patience=100,
        progress=False,
    )
    assert [h.lr for h in r.history] == [0.01] * 5 + [0.005]


def test_training_accepts_plain_sequence_of_tuples(tiny_source):
    items = [tiny_source[i] for i in range(len(tiny_source))]
    r = train_em(
        EMConfig(arch="em1", preset="lite"), items, items, epochs=1, batch_size=16, progress=False
    )
    assert len(r.history) == 1


def _tags():
    o = ["success"] * 100 + ["failure"] * 300 + ["collided"] * 100
    o += ["success"] * 300 + ["failure"] * 50 + ["collided"] * 40
    return SampleTags(np.array(o), np.array(["gm1"] * 500 + ["gm2"] * 390))


def _counts(tags, idx, gm):
    o = tags.outcome[idx[tags.gm[idx] == gm]]
    return {k: int((o == k).sum()) for k in ("success", "failure", "collided")}


def test_paper_policy_undersamples_gm1_with_ten_percent_collided():
    t = _tags()
    idx = SamplingPolicy().train_indices(t, np.random.default_rng(0))
    assert _counts(t, idx, "gm1") == {"success": 100, "failure": 90, "collided": 10}
    assert len(np.unique(idx[t.gm[idx] == "gm1"])) == 200


def test_paper_policy_oversamples_gm2_failures_and_drops_its_collisions():
    t = _tags()
    idx = SamplingPolicy().train_indices(t, np.random.default_rng(0))
    assert _counts(t, idx, "gm2") == {"success": 300, "failure": 300, "collided": 0}


def test_validation_keeps_gm1_collisions_and_drops_gm2_collisions():
    t = _tags()
    v = SamplingPolicy().val_indices(t)
    assert _counts(t, v, "gm1")["collided"] == 100
    assert _counts(t, v, "gm2")["collided"] == 0


def test_balance_none_keeps_classes_and_collided_share():
    t = _tags()
    idx = SamplingPolicy("none").train_indices(t, np.random.default_rng(0))
    assert _counts(t, idx, "gm1") == {"success": 100, "failure": 300, "collided": 33}


def test_policy_rejects_unknown_mode():
    with pytest.raises(ConfigError, match="undersample"):
        SamplingPolicy("smote")


def test_camera_frame_round_trip_and_grasp_vector_layout():
    rng = np.random.default_rng(1)
    w = np.concatenate(
        [
            rng.normal(size=(4, 10, 3)),
            random_quaternions(rng, 40).reshape(4, 10, 4),
            rng.uniform(0, 1, (4, 10, 20)),
        ],
        axis=-1,
    )
    T = pose_to_matrix(np.array([0.3, -0.2, 0.8]), random_quaternions(rng, 1)[0])
    w_cam = to_camera_frame(w, T)
    back = to_world_frame(w_cam, T)
    assert np.allclose(back[..., :3], w[..., :3])
    assert np.allclose(np.abs(np.sum(back[..., 3:7] * w[..., 3:7], -1)), 1.0)
    assert np.allclose(w_cam[..., 7:], w[..., 7:])
    g = grasp_vector(w_cam, np.array([0, 3, 9, 1]))
    assert g.shape == (4, 280) and g.dtype == np.float32
    w2, t2 = split_grasp_vector(g)
    assert np.allclose(w2, w_cam, atol=1e-5) and list(t2) == [0, 3, 9, 1]


def test_balanced_validation_loss_weights_both_classes_equally():
    import math

    import torch

    from ddg.em._train import _run

    class Sure(torch.nn.Module):  # always p(success) = 0.9
        def forward(self, img, g):
            return torch.tensor([[0.0, math.log(9.0)]]).repeat(len(img), 1)

    y = torch.tensor([1] + [0] * 9)  # one success in ten
    loader = [(torch.zeros(10, 3, 4, 4), torch.zeros(10, 2), y)]
    loss, acc, conf, balanced = _run(Sure(), loader, None, "cpu", None)
    lp, ln = -math.log(0.9), -math.log(0.1)
    assert loss == pytest.approx((lp + 9 * ln) / 10) and acc == pytest.approx(0.1)
    assert balanced == pytest.approx((lp + ln) / 2)
    assert list(conf) == [1, 9, 0, 0]


def test_frozen_trunk_cache_trains_as_without_it(tiny_source):
    cfg = EMConfig(arch="em1", preset="lite")
    kw = dict(epochs=2, batch_size=16, progress=False, seed=1)
    a = train_em(cfg, tiny_source, tiny_source, model=build_model(cfg), **kw)
    b = train_em(cfg, tiny_source, tiny_source, model=build_model(cfg), cache_trunk=False, **kw)
    assert build_model(cfg).trunk_frozen() and not build_model(EMConfig(arch="em2")).trunk_frozen()
    for ra, rb in zip(a.history, b.history, strict=True):
        assert ra.train_loss == pytest.approx(rb.train_loss, rel=1e-4)
        assert ra.val_loss == pytest.approx(rb.val_loss, rel=1e-4)
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.allclose(sa[k], sb[k], atol=1e-5) for k in sa)


def test_upright_turns_the_stored_image_before_the_trunk():
    cfg = EMConfig(arch="em1", preset="lite")
    plain = build_model(cfg).eval()
    turned = build_model(dataclasses.replace(cfg, upright=True)).eval()
    ramp = torch.linspace(0, 1, 224)[:, None].expand(224, 224)  # a table-to-top gradient
    x, g = ramp.expand(2, 3, 224, 224).contiguous(), torch.rand(2, 280)
    with torch.no_grad():
        assert torch.allclose(turned(x, g), plain(x.flip(-2, -1), g), atol=1e-5)
        a, b = turned.image_features(x), plain.image_features(x)
        assert (a - b).abs().max() > 1e-2 * b.abs().max()
    assert EMConfig.from_dict(turned.config.to_dict()).upright
