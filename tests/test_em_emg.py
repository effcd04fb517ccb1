"""EM-G: features read from the hand's frames, batched ranking over per-view caches, gradients
for tuning, checkpoints, and ``ddg train-em --arch emg`` on the bundled store."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from ddg.cli import main
from ddg.data import Dataset
from ddg.data._frames import to_frame
from ddg.em import (
    EMG,
    EMGConfig,
    EMGInput,
    EMGRanker,
    emg_samples,
    emg_view,
    grasp_vector,
    load_checkpoint,
    make_ranker,
    save_checkpoint,
)
from ddg.geometry import invert
from ddg.hands import load_hand

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
SCENE = "can_017-0"


@pytest.fixture(scope="module")
def model() -> EMG:
    torch.manual_seed(0)
    return EMG(EMGConfig.for_hand(load_hand("dlr2"))).eval()


@pytest.fixture(scope="module")
def scene():
    with Dataset.open(DEMO) as ds:
        a = ds.scene_arrays(SCENE)
        rows = ds.grasps(where=f"scene_id = '{SCENE}'", columns=["grasp_id", "grasp_type"],
                         order_by="grasp_id").to_pydict()  # fmt: skip
    row_of = {int(g): k for k, g in enumerate(a["grasp_ids"])}
    world = a["traj_world"][[row_of[int(g)] for g in rows["grasp_id"]]]
    v = a["views"][0]
    cam = to_frame(world, np.broadcast_to(invert(v.T_world_cam), (len(world), 4, 4)))
    g = grasp_vector(cam, np.asarray(rows["grasp_type"]))
    return EMGInput(a["clouds"][0], v.T_world_cam, v.intrinsics), torch.as_tensor(g), world


def test_camera_frame_grasps_map_back_to_the_world(model, scene):
    view_in, g, world = scene
    ww = model.world_waypoints(emg_view(view_in, model.config), g).detach().numpy()
    np.testing.assert_allclose(ww[..., :3], world[..., :3], atol=1e-5)
    q, q0 = ww[..., 3:7], world[..., 3:7]
    assert np.allclose(np.abs((q * q0).sum(-1)), 1.0, atol=1e-5)  # same rotation (q ~ -q)


def test_distance_channel_sees_the_object_from_the_hand(model, scene):
    view_in, g, _ = scene
    ev = emg_view(view_in, model.config)
    f = model.features(ev, g)
    n = len(model.basis) + len(model.config.approach_waypoints) * len(model.palm_rows)
    assert f.shape == (len(g), model.n_features) and model.n_features == 3 * n + 20 + 10 + 9
    dist = f[:, :n] * model.config.clip_m
    assert float(dist.min()) < 0.01  # some link point touches the cloud at the grasp
    # the same grasps moved 1 m away see nothing: every distance is the clip
    far = g.clone()
    far[:, 0:270:27] += 1.0
    d_far = model.features(ev, far)[:, :n] * model.config.clip_m
    assert torch.allclose(d_far, torch.full_like(d_far, model.config.clip_m), atol=1e-4)


def test_occlusion_channel_is_positive_behind_the_visible_surface(model, scene):
    view_in, _, _ = scene
    ev = emg_view(view_in, model.config)
    cloud = torch.as_tensor(view_in.cloud_world, dtype=torch.float32)
    T = torch.as_tensor(view_in.T_world_cam, dtype=torch.float32)
    centre = cloud.mean(0)
    ray = torch.nn.functional.normalize(centre - T[:3, 3], dim=0)
    # a point 4 cm past the centre along the camera ray is hidden; 30 cm before it is seen free
    behind, front = centre + 0.04 * ray, centre - 0.3 * ray
    for p, sign in ((behind, 1.0), (front, -1.0)):
        p_cam = (p - T[:3, 3]) @ T[:3, :3]
        fx, fy, cx, cy = ev.K
        u = int(fx * p_cam[0] / p_cam[2] + cx)
        v = int(fy * p_cam[1] / p_cam[2] + cy)
        assert np.sign(float(p_cam[2] - ev.zbuf[0, 0, v, u])) == sign


def test_ranker_scores_1000_candidates_in_batches_like_one_by_one(model, scene):
    view_in, g, _ = scene
    r = EMGRanker(model, batch_size=64)
    s = r.score(view_in, g)
    one = np.array([r.score(view_in, g[i : i + 1])[0] for i in range(5)])
    np.testing.assert_allclose(s[:5], one, atol=1e-5)
    assert s.shape == (len(g),) and np.all((s >= 0) & (s <= 1))
    assert r.view_features(view_in) is r.view_features(view_in)  # the view cache is kept


def test_objective_is_differentiable_in_the_grasp(model, scene):
    view_in, g, _ = scene
    fn = EMGRanker(model).objective(view_in)
    x = g[:4].clone().requires_grad_(True)
    fn(x).sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()
    last = slice(9 * 27, 9 * 27 + 3)  # the grasp waypoint's wrist position moves the score
    assert float(x.grad[:, last].abs().sum()) > 0
    step = torch.zeros_like(x)
    step[:, last] = 1e-5 * x.grad[:, last] / x.grad[:, last].norm(dim=1, keepdim=True)
    with torch.no_grad():
        assert bool((fn(x + step) > fn(x)).all())  # up the gradient, the score rises


def test_checkpoint_round_trip_gives_the_same_scores(model, scene, tmp_path):
    view_in, g, _ = scene
    path = save_checkpoint(tmp_path / "emg.safetensors", model, model.config, {"metrics": {}})
    loaded, config, side = load_checkpoint(path, hand="dlr2", arch="emg")
    assert side["arch"] == "emg" and isinstance(loaded, EMG)
    r = make_ranker(loaded, config)
    assert r.view_input == "cloud"
    np.testing.assert_allclose(r.score(view_in, g), EMGRanker(model).score(view_in, g), atol=1e-6)


def test_samples_pair_each_grasp_with_several_views(model):
    all_views = emg_samples(model, DEMO, f"scene_id = '{SCENE}'", "all", max_views=3,
                            progress=False)  # fmt: skip
    paired = emg_samples(model, DEMO, f"scene_id = '{SCENE}'", "paired", progress=False)
    assert len(paired) == 100 and len(all_views) == 300
    assert sorted(np.unique(all_views.grasp_id, return_counts=True)[1]) == [3] * 100
    assert all_views.features.dtype == np.float16


def test_train_em_emg_writes_a_checkpoint_that_ranks(tmp_path, capsys):
    out = tmp_path / "emg.safetensors"
    argv = ["train-em", "--data", str(DEMO), "--arch", "emg", "--out", str(out),
            "--train-where", f"scene_id = '{SCENE}'", "--val-where", "scene_id = 'mug_021-0'",
            "--views", "all", "--max-views", "2", "--epochs", "2", "--json"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["train"]["rows"] == 200 and summary["val"]["rows"] == 100
    model, config, _ = load_checkpoint(out, hand="dlr2")
    assert isinstance(model, EMG) and config.arch == "emg"


def test_ensemble_averages_its_members_probabilities(scene):
    view_in, g, _ = scene
    torch.manual_seed(1)
    ens = EMG(EMGConfig.for_hand(load_hand("dlr2"), members=3)).eval()
    v = emg_view(view_in, ens.config)
    with torch.no_grad():
        f = ens.features(v, g)
        p = torch.stack([torch.softmax(m(f), -1) for m in ens.mlp.members]).mean(0)
        np.testing.assert_allclose(torch.softmax(ens.head(f), -1), p, atol=1e-6)
    assert not torch.equal(ens.mlp.members[0][0].weight, ens.mlp.members[1][0].weight)


def test_train_em_emg_ensemble_trains_each_member_and_round_trips(tmp_path, capsys, scene):
    out = tmp_path / "emg3.safetensors"
    argv = ["train-em", "--data", str(DEMO), "--arch", "emg", "--out", str(out),
            "--train-where", f"scene_id = '{SCENE}'", "--val-where", "scene_id = 'mug_021-0'",
            "--members", "2", "--rank-weight", "0.5", "--epochs", "2", "--json"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    m = summary["metrics"]
    assert len(m["member_best_epochs"]) == 2 and "val_loss_balanced" in m["ensemble"]
    assert {h["member"] for h in m["history"]} == {0, 1}
    assert all(h["train_rank_loss"] > 0 for h in m["history"])
    model, config, _ = load_checkpoint(out, hand="dlr2")
    assert config.members == 2 and len(model.mlp.members) == 2
    view_in, g, _ = scene
    s = make_ranker(model, config).score(view_in, g)
    assert s.shape == (len(g),) and np.all((s > 0) & (s < 1)) and s.std() > 0


def test_ranking_loss_pass_lowers_the_ranking_loss_of_a_block(model):
    from ddg.em._emg_train import _rank_pass

    s = emg_samples(model, DEMO, f"scene_id = '{SCENE}'", "all", max_views=2, progress=False)
    assert len(np.unique(s.group)) == 2 and s.tags.label.any() and not s.tags.label.all()
    torch.manual_seed(0)
    mlp = EMG(EMGConfig.for_hand(load_hand("dlr2"), dropout=0.0)).mlp
    opt = torch.optim.Adam(mlp.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    losses = [_rank_pass(mlp, opt, s, rng, 1.0, per_step=1) for _ in range(20)]
    assert losses[-1] < 0.8 * losses[0]
