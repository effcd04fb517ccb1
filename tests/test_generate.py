"""Data generation: the paper's steps per scene, resumable, left-out scenes, local and Ray."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.data import Dataset
from ddg.data._generate import GenerateConfig, generate, plan_scenes
from ddg.errors import ConfigError
from ddg.geometry import invert, transform_points
from ddg.gm import GM1, learn_grasp_model
from ddg.gm._synthetic import synthetic_can_demonstration


@pytest.fixture(scope="module")
def can_gm():
    demo, _ = synthetic_can_demonstration(0)
    return GM1([learn_grasp_model(demo)])


@pytest.fixture(scope="module")
def store(tmp_path_factory, can_gm):
    root = tmp_path_factory.mktemp("gen") / "store"
    config = GenerateConfig(split="test", scenes=4, per_type=6, n_views=8)
    summary = generate(root, config, progress=False, gm=can_gm)
    return root, config, summary


def test_plan_is_deterministic_and_cycles_the_split():
    ids = plan_scenes("test", 50)
    assert ids == plan_scenes("test", 50)
    assert ids[0].endswith("-0") and ids[44].endswith("-1")


def test_every_planned_scene_is_written_or_left_out(store):
    root, config, s = store
    assert s["planned"] == config.scenes
    assert s["written"] + s["left_out"] == config.scenes
    with Dataset.open(root) as ds:
        assert ds.count_scenes() == s["written"]
        scenes_with_grasps = set(ds.grasps(columns=["scene_id"]).column("scene_id").to_pylist())
        assert len(scenes_with_grasps) == s["written"]


def test_written_scenes_have_a_success_and_grasps_ranked(store):
    root, _, s = store
    if s["written"] == 0:
        pytest.skip("the synthetic can model found no success on these scenes")
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["scene_id", "gm_rank", "outcome", "view_id"]).to_pylist()
    by_scene = {}
    for r in g:
        by_scene.setdefault(r["scene_id"], []).append(r)
    for rows in by_scene.values():
        assert any(r["outcome"] == "success" for r in rows)
        assert sorted(r["gm_rank"] for r in rows) == list(range(len(rows)))
        # Grasps are paired with the further views, not the generating view I0.
        assert all(r["view_id"] != 0 for r in rows)


def test_camera_frame_trajectory_matches_its_view(store):
    root, _, s = store
    if s["written"] == 0:
        pytest.skip("no scene written")
    with Dataset.open(root) as ds:
        gid = ds.grasps(where="outcome = 'success'", columns=["grasp_id"], limit=1)
        a = ds.grasp_arrays(gid.column("grasp_id")[0].as_py())
    p_cam = transform_points(invert(a["view"].T_world_cam), a["traj_world"][:, :3].astype(float))
    np.testing.assert_allclose(p_cam, a["traj_cam"][:, :3], atol=1e-5)
    assert a["recording"] is not None


def test_rerun_resumes_without_duplicates(store, can_gm):
    root, config, s = store
    again = generate(root, config, progress=False, gm=can_gm)
    assert again["already_done"] == config.scenes and again["written"] == 0
    with Dataset.open(root) as ds:
        ids = ds.grasps(columns=["grasp_id"]).column("grasp_id").to_pylist()
    assert len(ids) == len(set(ids))


def test_bad_config_is_an_error():
    with pytest.raises(ConfigError, match="split"):
        GenerateConfig(split="holdout")
    with pytest.raises(ConfigError, match="gm2"):
        GenerateConfig(gm="gm2")


def _committed_scenes(root) -> int:
    d = root / "index" / "scenes"
    return len(list(d.glob("*.parquet"))) if d.is_dir() else 0


def test_kill_9_then_the_same_command_completes_the_set(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    root = tmp_path / "store"
    cmd = [sys.executable, "-m", "ddg.cli", "generate", "--out", str(root), "--split", "test",
           "--scenes", "3", "--per-type", "1", "--n-views", "6", "--json"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 240
    while _committed_scenes(root) + len(list((root / "meta").glob("left_out/*"))) < 1:
        assert proc.poll() is None, "generation ended before it could be killed"
        assert time.monotonic() < deadline, "no scene committed in time"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stderr
    import json

    summary = json.loads(done.stdout)
    assert summary["already_done"] >= 1
    assert summary["already_done"] + summary["written"] + summary["left_out"] == 3
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["grasp_id", "scene_id"]).to_pylist()
        n_scenes = ds.count_scenes()
    ids = [r["grasp_id"] for r in g]
    assert len(ids) == len(set(ids)), "a grasp was written twice"
    per_scene = {}
    for r in g:
        per_scene[r["scene_id"]] = per_scene.get(r["scene_id"], 0) + 1
    assert len(per_scene) == n_scenes
    assert all(n == 10 for n in per_scene.values()), per_scene  # one per grasp type, none lost


def test_ray_runs_the_same_scene_tasks(tmp_path):
    pytest.importorskip("ray")
    config = GenerateConfig(split="test", scenes=1, per_type=1, n_views=4)
    summary = generate(tmp_path / "ray", config, ray_address="local", progress=False)
    local = generate(tmp_path / "local", config, progress=False)
    assert summary["grasps"] == local["grasps"] == 10
    assert summary["outcomes"] == local["outcomes"]


def test_a_view_too_sparse_for_the_gm_leaves_the_scene_out(tmp_path):
    from ddg.errors import SensingError

    class SparseGM:
        def propose(self, *args, **kwargs):
            raise SensingError("cloud of 405 points gave 37 valid surface features")

    config = GenerateConfig(split="test", scenes=2, per_type=1, n_views=3)
    s = generate(tmp_path / "s", config, progress=False, gm=SparseGM())
    assert s["left_out"] == 2 and s["written"] == 0
    assert sorted(p.name for p in (tmp_path / "s" / "meta" / "left_out").iterdir()) == sorted(
        plan_scenes("test", 2)
    )
