"""ddg.record: .rrd files that rerun verifies, with the expected entities, timelines, blueprint."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

os.environ["RERUN_TELEMETRY_ENABLED"] = "false"

import rerun as rr  # noqa: E402
import tyro  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

from ddg._commands.record import Record  # noqa: E402
from ddg.errors import ConfigError, DatasetError, DdgError  # noqa: E402
from ddg.record import (  # noqa: E402
    FULL_MESHES,
    GraspSelection,
    build_blueprint,
    crop_pinhole,
    key_frames,
    load_layout,
    log_densities,
    log_trial,
    log_trial_per_frame,
    log_tuning,
    record_scene,
    views_showing,
    without_views,
)

_RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
_ENV = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    from ddg.data import Dataset, DatasetWriter
    from ddg.data._synthetic import synthetic_scene

    root = tmp_path_factory.mktemp("record") / "store"
    kw = synthetic_scene(0, n_grasps=12, n_views=3)
    rng = np.random.default_rng(0)
    kw["clouds"] = [rng.normal(0, 0.05, (200, 3)).astype(np.float32) for _ in kw["views"]]
    with DatasetWriter(root, orphan_age_s=0) as w:
        w.write_scene(**kw)
    ds = Dataset.open(root)
    yield ds, kw
    ds.close()


@pytest.fixture(scope="module")
def recorded(store, tmp_path_factory):
    ds, kw = store
    out = tmp_path_factory.mktemp("rrd") / "scene.rrd"
    summary = record_scene(out, ds, kw["scene"].scene_id)
    return out, summary, kw


def _chunks(path: Path, blueprint: bool = False):
    r = RrdReader(path)
    stores = r.blueprints() if blueprint else r.recordings()
    assert len(stores) == 1
    return list(r.stream(store=stores[0]))


def _rows(path: Path) -> tuple[set[str], Counter]:
    """Entity paths, and temporal rows per (entity, timeline)."""
    paths, rows = set(), Counter()
    for c in _chunks(path):
        paths.add(c.entity_path)
        if not c.is_static:
            for t in c.timeline_names:
                rows[(c.entity_path, t)] += c.num_rows
    return paths, rows


def _bar_scores(path: Path, prefix: str) -> np.ndarray:
    """Score per rank of a ranking's static bar charts (one per outcome, 0 at other ranks)."""
    total = None
    for c in _chunks(path):
        if c.entity_path == prefix or c.entity_path.startswith(prefix + "/"):
            (tensor,) = c.to_record_batch().column("BarChart:values").to_pylist()[0]
            v = np.asarray(tensor["buffer"], np.float64)
            total = v if total is None else total + v
    assert total is not None, f"no bar chart under {prefix}"
    return total


def _n_views(path: Path) -> int:
    """Views in a recording's blueprint."""
    return sum(
        any("ViewBlueprint:class_identifier" in n for n in c.to_record_batch().schema.names)
        for c in _chunks(path, blueprint=True)
    )


def _rerun(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([_RERUN, *args], capture_output=True, text=True, env=_ENV, timeout=60)


@pytest.mark.skipif(_RERUN is None, reason="the rerun CLI is not installed")
def test_recorded_file_passes_rrd_verify(recorded):
    out, _, _ = recorded
    res = _rerun("rrd", "verify", str(out))
    assert res.returncode == 0, res.stderr
    assert "verified without error" in res.stdout + res.stderr


def test_recording_holds_the_scene_candidates_ranking_and_trials(recorded):
    out, summary, kw = recorded
    paths, rows = _rows(out)
    n = len(kw["grasps"])
    for p in ("/world/table", "/world/object", "/world/cameras/view_00", "/world/clouds/view_02"):
        assert p in paths
    # the best FULL_MESHES ranks are hand meshes, the rest skeletons under candidates/more
    assert n > FULL_MESHES
    assert {f"/world/candidates/rank_{r:02d}" for r in range(FULL_MESHES)} <= paths
    assert {f"/world/candidates/more/rank_{r:02d}" for r in range(FULL_MESHES, n)} <= paths
    # the ranking is static bars per outcome (shown on any timeline): every rank in one of them
    bars = [p for p in paths if p.startswith("/ranking/gm/")]
    assert bars and not [k for k in rows if k[0].startswith("/ranking")]
    # the gm rank is the order: rank r is the grasp with gm_rank r, whose recording is recs[r]
    recs = kw["recordings"]
    assert summary.n_candidates == n and summary.n_trials == sum(r is not None for r in recs)
    for r, rec in enumerate(recs):
        root = f"/world/trials/rank_{r:02d}"
        if rec is None:
            assert f"{root}/hand/palm" not in paths and f"{root}/skeleton" not in paths
            continue
        if r < FULL_MESHES:  # in full: every frame
            for e in ("hand/palm", "hand/thumb_distal", "object", "contacts", "forces"):
                assert rows[(f"{root}/{e}", "sim_time")] == rec.n_frames, e
        else:  # key frames: phase changes and the last frame, no meshes
            k = len(key_frames(rec))
            assert 2 <= k < rec.n_frames and f"{root}/hand/palm" not in paths
            for e in ("skeleton", "object", "contacts"):
                assert rows[(f"{root}/{e}", "sim_time")] == k, e
        assert rows[(f"{root}/events", "sim_time")] >= 2  # phase changes + outcome


def test_recording_opens_on_sim_time_framed_on_the_object(recorded, store):
    """The blueprint picks sim_time (every view has data at first open) and starts each 3-D
    view's eye on the object, at a distance where it fills a good part of the view."""
    out, _, kw = recorded
    names = set()
    eye = None
    for c in _chunks(out, blueprint=True):
        batch = c.to_record_batch()
        names.update(batch.schema.names)
        for col in batch.schema.names:
            if col.endswith("EyeControls3D:position"):
                eye = np.asarray(batch.column(col).to_pylist()[0], np.float64).ravel()
    timeline = [n for n in names if n.endswith("TimePanelBlueprint:timeline")]
    assert timeline, sorted(n for n in names if "TimePanel" in n)
    assert eye is not None
    centre = kw["scene"].position
    assert 0.2 < np.linalg.norm(eye - centre) < 1.0


def test_hand_meshes_are_static_and_only_transforms_move(recorded):
    out, _, _ = recorded
    for c in _chunks(out):
        names = c.to_record_batch().schema.names
        if "/hand/" in c.entity_path:
            has_mesh = any(n.startswith("Mesh3D:") for n in names)
            assert has_mesh == c.is_static, c.entity_path


def test_blueprint_is_stored_in_the_file_and_made_active(recorded):
    out, summary, _ = recorded
    chunks = _chunks(out, blueprint=True)
    layout = load_layout()
    views = [c for c in chunks if any("ViewBlueprint:class_identifier" in n
                                      for n in c.to_record_batch().schema.names)]  # fmt: skip
    # a recording without a tuning run leaves out the two tuning views, which would be empty,
    # one without --why the two saliency views, and one ranked by GM1 the GM1 view meant to
    # stand beside an EM's ranking
    tuning = views_showing(layout, "tune", "world/tune")
    assert sorted(tuning) == ["tune", "tune_score"]
    assert len(views) == len(layout["view"]) - 5 and summary.blueprint == "rerun_scene"
    if _RERUN is not None:
        printed = _rerun("rrd", "print", str(out)).stdout
        assert "BlueprintActivationCommand" in printed and "make_active: true" in printed


@pytest.mark.parametrize(
    ("argv", "error", "match"),
    [
        (["--scene", "nope-0"], DatasetError, "no scene 'nope-0'.*scenes:"),
        (["--grasps", "top:0"], ConfigError, "top:N needs an integer N >= 1"),
        (["--grasps", "12345"], DatasetError, "grasp ids 12345 are not in scene"),
        (["--grasps", "a,b"], ConfigError, "expected all, top:N or comma-separated"),
        (["--em", "x.safetensors"], DdgError, "does not exist"),
    ],
)
def test_bad_input_is_one_clear_error_and_writes_nothing(store, tmp_path, argv, error, match):
    ds, kw = store
    out = tmp_path / "bad.rrd"
    args = ["--data", str(ds.root), "--scene", kw["scene"].scene_id, "--out", str(out), *argv]
    with pytest.raises(error, match=match):
        tyro.cli(Record, args=args).run()
    assert not out.exists()


def test_top_n_and_ids_keep_the_ranking_order(store, tmp_path):
    ds, kw = store
    sid = kw["scene"].scene_id
    ids = ds.grasps(f"scene_id = '{sid}'", columns=["grasp_id"], order_by="gm_rank")
    ids = ids.column("grasp_id").to_pylist()
    s = record_scene(tmp_path / "top.rrd", ds, sid, grasps="top:3", trials=False)
    paths, rows = _rows(tmp_path / "top.rrd")
    assert s.n_candidates == 3 and len(_bar_scores(tmp_path / "top.rrd", "/ranking/gm")) == 3
    assert "/world/candidates/rank_03" not in paths and not any("trials" in p for p in paths)
    sel = GraspSelection.parse(f"{ids[5]},{ids[1]}")
    s = record_scene(tmp_path / "ids.rrd", ds, sid, grasps=sel, trials=False)
    assert s.n_candidates == 2


def test_per_frame_baseline_logs_the_same_rows_as_send_columns(store, tmp_path):
    from ddg.hands import load_hand

    ds, kw = store
    hand = load_hand("dlr2")
    rec_data = next(r for r in kw["recordings"] if r is not None)
    counts = []
    for fn, name in ((log_trial, "cols.rrd"), (log_trial_per_frame, "rows.rrd")):
        rec = rr.RecordingStream("ddg-test")
        rec.save(tmp_path / name)
        fn(rec, hand, rec_data, "world/trials/t", outcome="failure", cause="slipped")
        rec.flush()
        rec.disconnect()
        rows = _rows(tmp_path / name)[1]
        counts.append({k: v for k, v in rows.items() if k[1] == "sim_time"})  # not log_time
    assert counts[0] == counts[1] and len(counts[0]) == 16 + 4


def test_tuning_and_densities_are_logged(tmp_path):
    from ddg.hands import load_hand
    from ddg.opt import TuneResult

    hand = load_hand("dlr2")
    k, w = 6, 10
    path = np.tile(hand.waypoint(pos=(0.0, 0.0, 0.5)), (k + 1, w, 1))
    path[:, :, 2] += np.linspace(0, 0.1, k + 1)[:, None]
    result = TuneResult("ga1", path[-1], 0, path, np.linspace(0.2, 0.8, k + 1), 0.8,
                        np.ones(k, bool))  # fmt: skip
    rec = rr.RecordingStream("ddg-test")
    rec.save(tmp_path / "tune.rrd")
    log_tuning(rec, hand, result, np.eye(4))
    samples = {
        "palm": (np.zeros((5, 3)), np.ones(5) / 5),
        "fore_distal": (np.ones((3, 3)), np.ones(3)),
    }
    log_densities(rec, samples)
    rec.flush()
    rec.disconnect()
    paths, rows = _rows(tmp_path / "tune.rrd")
    # the iterates move on `iteration`; the scores and the tuned grasp are static
    assert np.allclose(_bar_scores(tmp_path / "tune.rrd", "/tune/ga1/score"), result.scores)
    assert rows[("/world/tune/ga1/hand/palm", "iteration")] == k + 1
    assert "/world/tune/ga1/final/palm" in paths
    assert {"/world/densities/palm", "/world/densities/fore_distal"} <= paths


def test_crop_pinhole_is_the_camera_turned_half_a_turn():
    from ddg.sensing import CARMINE_1_09, View

    T, pinhole = crop_pinhole(View(np.eye(4), CARMINE_1_09, 0))
    assert np.allclose(T[:3, :3], np.diag([-1.0, -1.0, 1.0]))
    K = np.asarray(pinhole.image_from_camera.as_arrow_array().to_pylist()[0]).reshape(3, 3).T
    assert np.allclose(K[:2, 2], 112.0)  # the 460 x 460 crop is centred on the optical axis
    # a point to the camera's right (+x) shows on the left of the flipped DDG image
    p = T[:3, :3].T @ np.array([0.05, 0.0, 1.0])
    assert (K @ (p / p[2]))[0] < 112.0


def test_layout_errors_name_the_file_and_the_valid_values(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('root = "main"\n[group.main]\nkind = "stack"\nitems = ["x"]\n')
    with pytest.raises(ConfigError, match=r"bad\.toml.*kind 'stack'; known: grid, horizontal"):
        load_layout(bad)
    bad.write_text('root = "main"\ncolour = 1\n[group.main]\nkind = "tabs"\nitems = ["x"]\n')
    with pytest.raises(ConfigError, match="unknown keys colour"):
        load_layout(bad)
    bad.write_text('root = "main"\n[group.main]\nkind = "tabs"\nitems = ["x"]\n')
    with pytest.raises(ConfigError, match="item 'x' is neither a group nor a view"):
        build_blueprint(bad)


def test_em_checkpoint_ranks_by_descending_success_probability(tmp_path):
    from ddg.data import Dataset, DatasetWriter
    from ddg.data._synthetic import synthetic_scene
    from ddg.em import EMConfig, build_model, save_checkpoint

    ckpt = save_checkpoint(tmp_path / "em1", build_model(EMConfig(arch="em1", preset="lite")))
    kw = synthetic_scene(1, n_grasps=8, n_views=2)
    kw["em_images"] = np.random.default_rng(1).uniform(0, 1, (2, 224, 224, 3)).astype(np.float16)
    with DatasetWriter(tmp_path / "s", orphan_age_s=0) as w:
        w.write_scene(**kw)
    with Dataset.open(tmp_path / "s") as ds:
        s = record_scene(tmp_path / "em.rrd", ds, kw["scene"].scene_id, em=ckpt, trials=False)
    assert s.ranker == "EM em1" and s.n_candidates == 8
    gm = _bar_scores(tmp_path / "em.rrd", "/ranking/gm")  # GM1's ranking beside the EM's
    assert len(gm) == 8 and np.all(np.diff(gm) <= 0)
    # no tuning, no trial, no saliency
    assert _n_views(tmp_path / "em.rrd") == len(load_layout()["view"]) - 6
    scores = _bar_scores(tmp_path / "em.rrd", "/ranking/em")
    assert len(scores) == 8 and np.all(np.diff(scores) <= 0)


def test_scene_recordings_read_at_once_match_the_per_grasp_reads(store):
    ds, kw = store
    got = ds.scene_recordings(kw["scene"].scene_id)
    assert len(got) == len(kw["grasps"])
    for gid, rec in got.items():
        one = ds.grasp_arrays(gid)["recording"]
        assert (rec is None) == (one is None)
        if rec is not None:
            for f in ("time", "joints", "object_pose", "contact_pos", "contact_offsets"):
                assert np.array_equal(getattr(rec, f), getattr(one, f)), f
    with pytest.raises(DatasetError, match="no grasps of scene 'nope-0'"):
        ds.scene_recordings("nope-0")


def test_record_flags_add_gm1_densities_and_tuning_runs(tmp_path):
    """--densities and --tune of `ddg record` (issue #18), on a bundled demo scene."""
    from ddg.data import Dataset
    from ddg_viz._defaults import DEMO_DATA

    if not (DEMO_DATA / "meta" / "info.json").is_file():
        pytest.skip(f"no bundled demo store at {DEMO_DATA}")
    out = tmp_path / "flags.rrd"
    with Dataset.open(DEMO_DATA) as ds:
        s = record_scene(out, ds, "can_017-0", grasps="top:3", trials=False, densities=True,
                         tune=("GA1",))  # fmt: skip
    paths, rows = _rows(out)
    assert s.n_tunings == 1
    assert [p for p in paths if p.startswith("/world/densities/")]
    assert rows[("/world/tune/ga1/hand/palm", "iteration")] >= 2
    assert "/world/tune/ga1/final/palm" in paths
    with Dataset.open(DEMO_DATA) as ds, pytest.raises(ConfigError, match="--tune XX1"):
        record_scene(tmp_path / "bad.rrd", ds, "can_017-0", grasps="top:3", trials=False,
                     tune=("XX1",))  # fmt: skip
    assert not (tmp_path / "bad.rrd").exists()


def test_a_failure_half_way_leaves_the_earlier_file_as_it_was(store, tmp_path, monkeypatch):
    import ddg.record._store as store_mod

    ds, kw = store
    out = tmp_path / "scene.rrd"
    out.write_bytes(b"an earlier recording")

    def boom(*a, **k):
        raise DatasetError("array group is unreadable")

    monkeypatch.setattr(store_mod, "log_candidates", boom)
    with pytest.raises(DatasetError, match="unreadable"):
        record_scene(out, ds, kw["scene"].scene_id)
    assert out.read_bytes() == b"an earlier recording"
    assert [p.name for p in tmp_path.iterdir()] == ["scene.rrd"]


def test_without_views_drops_emptied_groups_and_their_shares():
    layout = load_layout()
    out = without_views(layout, ["ranking", "ranking_gm", "tune_score", "why_joints"])
    assert "plots" not in out["group"] and "rankings" not in out["group"]
    assert "ranking" not in out["view"]
    side = out["group"]["side"]
    assert side["items"] == ["images", "events"] and side["shares"] == [2, 1]
    assert "plots" in layout["group"]  # the loaded layout is left as it was
    with pytest.raises(ConfigError, match="no view is left"):
        without_views(layout, list(layout["view"]))


def test_record_why_logs_the_saliency_of_the_top_candidate(tmp_path):
    """--why (issue #17): gradient arrows at the wrist, per-joint bars and the occlusion map of
    the EM's top candidate, and the blueprint shows their views."""
    from ddg.data import Dataset
    from ddg.em import shipped_checkpoint
    from ddg_viz._defaults import DEMO_DATA

    if not (DEMO_DATA / "meta" / "info.json").is_file():
        pytest.skip(f"no bundled demo store at {DEMO_DATA}")
    out = tmp_path / "why.rrd"
    with Dataset.open(DEMO_DATA) as ds:
        record_scene(out, ds, "can_017-0", grasps="top:3", trials=False,
                     em=shipped_checkpoint(), why=True)  # fmt: skip
    paths, _ = _rows(out)
    assert {"/world/why/arrows", "/why/joints", "/why/occlusion", "/world/why/cloud"} <= paths
    joints = _bar_scores(out, "/why/joints")
    assert joints.shape == (20,) and np.abs(joints).max() > 0
    n_plain = _n_views(out)
    with Dataset.open(DEMO_DATA) as ds:
        record_scene(tmp_path / "plain.rrd", ds, "can_017-0", grasps="top:3", trials=False,
                     em=shipped_checkpoint())  # fmt: skip
    assert n_plain == _n_views(tmp_path / "plain.rrd") + 2
