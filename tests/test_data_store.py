"""The native store: round trips, concurrent reading, crash safety, versions, read-only."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from ddg.data import Dataset, DatasetWriter, GraspRecord, compact
from ddg.data import _writer as writer_mod
from ddg.data._synthetic import synthetic_batch, synthetic_scene, synthetic_scene_id
from ddg.errors import DatasetError


def _write(root, indices, **kw):
    w = DatasetWriter(root, orphan_age_s=0)
    ids = {i: w.write_scene(**synthetic_scene(i, **kw)) for i in indices}
    w.close()
    return ids


@pytest.fixture(scope="session")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("store") / "s"
    ids = _write(root, range(4))
    return root, ids


def test_round_trip_keeps_index_rows_and_arrays(store):
    root, ids = store
    ds = Dataset.open(root)
    src = synthetic_scene(2)
    g = ds.grasps(f"scene_id = '{src['scene'].scene_id}'", order_by="grasp_id").to_pylist()
    assert [r["grasp_id"] for r in g] == ids[2].tolist()
    for r, rec in zip(g, src["grasps"], strict=True):
        assert (r["grasp_type"], r["view_id"], r["gm_rank"], r["outcome"], r["cause"]) == (
            rec.grasp_type,
            rec.view_id,
            rec.gm_rank,
            rec.outcome,
            rec.cause,
        )
        assert r["likelihood"] == pytest.approx(rec.likelihood, rel=1e-6)
    k = 5
    a = ds.grasp_arrays(int(ids[2][k]))
    np.testing.assert_array_equal(a["traj_world"], src["trajectories"][k])
    view = src["views"][src["grasps"][k].view_id]
    np.testing.assert_array_equal(a["depth"], src["depth"][view.view_id])
    np.testing.assert_allclose(a["view"].T_world_cam, view.T_world_cam)
    # the camera-frame copy maps back to the world through the view's pose
    p_cam = a["traj_cam"][:, :3].astype(np.float64)
    p_world = p_cam @ view.T_world_cam[:3, :3].T + view.T_world_cam[:3, 3]
    np.testing.assert_allclose(p_world, src["trajectories"][k][:, :3], atol=1e-5)
    rec = src["recordings"][k]
    if rec is None:
        assert a["recording"] is None
    else:
        for name, arr in rec.to_arrays().items():
            np.testing.assert_array_equal(getattr(a["recording"], name), arr)
    s = ds.scene_arrays(src["scene"].scene_id)
    assert s["depth"].shape == (3, 224, 224) and s["traj_world"].shape == (12, 10, 27)
    np.testing.assert_array_equal(s["grasp_ids"], ids[2])
    assert ds.info["counts"] == {"scenes": 4, "grasps": 48}
    assert ds.info["hand"]["joint_names"][0] == "thumb_ABD"


def test_reader_sees_only_committed_scenes_while_writing(tmp_path):
    w = DatasetWriter(tmp_path / "s", orphan_age_s=0)
    w.write_scene(**synthetic_scene(0))
    reader = Dataset.open(tmp_path / "s")
    assert reader.count_scenes() == 1 and reader.count() == 12
    w.write_scene(**synthetic_scene(1))
    assert reader.count_scenes() == 2 and reader.count() == 24
    w.close()


def _crash_at(monkeypatch, step):
    real_write = writer_mod._write_parquet
    calls = []

    def write(table, final):
        calls.append(final)
        if step == "scenes" and "scenes" in str(final):
            raise KeyboardInterrupt("killed")
        real_write(table, final)

    def arrays(path, arrays):
        raise KeyboardInterrupt("killed")

    if step == "arrays":
        monkeypatch.setattr(writer_mod, "write_shard_arrays", arrays)
    monkeypatch.setattr(writer_mod, "_write_parquet", write)


@pytest.mark.parametrize("step", ["arrays", "scenes"])
def test_crash_mid_shard_leaves_scene_absent_and_resume_completes(tmp_path, monkeypatch, step):
    root = tmp_path / "s"
    _write(root, [0])
    with monkeypatch.context() as m:
        _crash_at(m, step)
        w = DatasetWriter(root, orphan_age_s=0)
        with pytest.raises(KeyboardInterrupt):
            w.write_scene(**synthetic_scene(1))
    ds = Dataset.open(root)
    assert ds.count_scenes() == 1 and ds.count() == 12
    w = DatasetWriter(root, orphan_age_s=0)  # the next writer cleans the partial shard
    leftovers = [p.name for p in (root / "index" / "grasps").iterdir()]
    assert leftovers == [w.scene_shard("bottle_000-1000") + ".parquet"]
    for i in (0, 1):  # a re-run of the same work skips what is committed
        if not w.has_scene(synthetic_scene(i)["scene"].scene_id):
            w.write_scene(**synthetic_scene(i))
    w.close()
    ids = ds.grasps(columns=["grasp_id"]).column(0).to_pylist()
    assert len(ids) == 24 == len(set(ids)) and ds.count_scenes() == 2


def test_partial_shard_written_by_hand_is_ignored(tmp_path):
    root = tmp_path / "s"
    _write(root, [0])
    (root / "index" / "grasps" / "s-deadbeef.parquet").write_bytes(b"PAR1 half a file")
    (root / "index" / "scenes" / "s-deadbeef.parquet.tmp-1-ab").write_bytes(b"junk")
    (root / "arrays" / "s-deadbeef.zarr").mkdir()
    assert Dataset.open(root).count() == 12
    w = DatasetWriter(root, orphan_age_s=0)
    assert not (root / "arrays" / "s-deadbeef.zarr").exists()
    assert not (root / "index" / "grasps" / "s-deadbeef.parquet").exists()
    w.close()


def test_writing_a_committed_scene_again_is_refused(store, tmp_path):
    root = tmp_path / "s"
    _write(root, [0])
    w = DatasetWriter(root)
    with pytest.raises(DatasetError, match="already in"):
        w.write_scene(**synthetic_scene(0))


def test_compact_merges_shards_atomically_and_keeps_every_row(tmp_path):
    root = tmp_path / "s"
    ids = _write(root, range(5))
    w = DatasetWriter(root, orphan_age_s=0)
    w.write_batch(*synthetic_batch(100, 3, mean_grasps=10))
    w.close()
    before = sorted(Dataset.open(root).grasps(columns=["grasp_id"]).column(0).to_pylist())
    out = compact(root)
    assert (out["before"], out["after"], out["arrays_before"], out["arrays_after"]) == (6, 1, 6, 1)
    ds = Dataset.open(root)
    assert sorted(ds.grasps(columns=["grasp_id"]).column(0).to_pylist()) == before
    assert len(os.listdir(root / "index" / "grasps")) == 1
    a = ds.grasp_arrays(int(ids[3][4]))
    np.testing.assert_array_equal(a["traj_world"], synthetic_scene(3)["trajectories"][4])
    w = DatasetWriter(root, orphan_age_s=0)  # appending after a merge still refuses repeats
    assert w.has_scene(synthetic_scene(3)["scene"].scene_id)
    w.write_scene(**synthetic_scene(9))
    w.close()
    assert compact(root)["after"] == 1 and Dataset.open(root).count() == len(before) + 12


def test_merge_interrupted_before_cleanup_hides_members(tmp_path):
    root = tmp_path / "s"
    _write(root, range(3))
    saved = {p: p.read_bytes() for p in (root / "index").rglob("*.parquet")}
    compact(root)
    for p, b in saved.items():  # as if the deletes after the commit never ran
        p.write_bytes(b)
    assert Dataset.open(root).count() == 36


def test_newer_format_version_is_refused_naming_it(tmp_path):
    root = tmp_path / "s"
    _write(root, [0])
    info = json.loads((root / "meta" / "info.json").read_text())
    (root / "meta" / "info.json").write_text(json.dumps({**info, "format_version": 99}))
    with pytest.raises(DatasetError, match="version 99"):
        Dataset.open(root)


@pytest.mark.parametrize("what", ["dir", "info"])
def test_missing_store_is_one_clear_error(tmp_path, what):
    if what == "info":
        (tmp_path / "s").mkdir()
    with pytest.raises(DatasetError, match="info.json|does not exist"):
        Dataset.open(tmp_path / "s")


def test_writing_to_read_only_store_is_refused(store, tmp_path):
    root, _ = store
    ds = Dataset.open(root)
    with pytest.raises(DatasetError, match="read-only"):
        ds.write_scene(**synthetic_scene(7))
    with pytest.raises(DatasetError, match="read-only"):
        ds.compact()
    ro = tmp_path / "ro"
    _write(ro, [0])
    os.chmod(ro / "meta", 0o555)
    try:
        if os.access(ro / "meta", os.W_OK):
            pytest.skip("running as a user who ignores permissions")
        with pytest.raises(DatasetError, match="read-only"):
            DatasetWriter(ro)
    finally:
        os.chmod(ro / "meta", 0o755)


def test_bad_inputs_name_the_scene(tmp_path):
    w = DatasetWriter(tmp_path / "s")
    kw = synthetic_scene(0)
    with pytest.raises(DatasetError, match="trajectories of scene bottle_000-1000"):
        w.write_scene(**{**kw, "trajectories": kw["trajectories"][:, :5]})
    bad = [GraspRecord(0, 7, 0.0, 0, "success")] * 12
    with pytest.raises(DatasetError, match="views"):
        w.write_scene(**{**kw, "grasps": bad})
    assert Dataset.open(tmp_path / "s").count() == 0


def test_synthetic_scene_id_is_the_built_scenes_id():
    for i in (0, 1, 293, 294, 18_495):
        assert synthetic_scene_id(i) == synthetic_scene(i, n_grasps=1, n_views=1)["scene"].scene_id
