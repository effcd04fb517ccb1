"""Array compaction: bit-identical reads, readers across the swap, crashes, idempotence, prune."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from ddg.data import Dataset, DatasetWriter, compact
from ddg.data import _compact as compact_mod
from ddg.data import _compact_arrays as arrays_mod
from ddg.data._synthetic import synthetic_batch, synthetic_scene
from ddg.errors import DatasetError

N_SCENES = 7


def _scene(i: int) -> dict:
    kw = synthetic_scene(i, n_grasps=9 + i, n_views=2 + i % 3)
    rng = np.random.default_rng(i)
    if i % 2 == 0:  # clouds on some scenes only, of varying size (one empty)
        kw["clouds"] = [rng.normal(size=(int(rng.integers(0, 40)), 3)) for _ in kw["views"]]
    if i % 3 == 0:
        kw["em_images"] = rng.normal(size=(len(kw["views"]), 224, 224, 3))
    if i == 5:
        kw["recordings"] = None
    return kw


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("compact") / "s"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in range(N_SCENES):
        w.write_scene(**_scene(i))
    w.write_batch(*synthetic_batch(100, 2, mean_grasps=6))  # a bulk shard without views
    w.close()
    return root


@pytest.fixture
def store(source, tmp_path):
    root = tmp_path / "s"
    shutil.copytree(source, root)
    return root


def _snapshot(ds: Dataset) -> dict:
    """Everything a reader can get: per grasp arrays + recording, per scene arrays."""
    out = {}
    for gid in ds.grasps(columns=["grasp_id"]).column(0).to_pylist():
        a = ds.grasp_arrays(gid)
        rec = a["recording"]
        out[gid] = {
            "traj_world": a["traj_world"],
            "traj_cam": a["traj_cam"],
            "depth": a["depth"],
            "rec": None if rec is None else rec.to_arrays(),
        }
    for sid in ds.scenes("n_views > 0", columns=["scene_id"]).column(0).to_pylist():
        s = ds.scene_arrays(sid)
        out[sid] = {k: s[k] for k in ("depth", "em", "traj_world", "traj_cam", "grasp_ids")}
        out[sid]["clouds"] = s["clouds"]
        out[sid]["recs"] = {
            g: None if r is None else r.to_arrays() for g, r in ds.scene_recordings(sid).items()
        }
    return out


def _assert_same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{path}[{i}]")
    elif a is None:
        assert b is None, path
    else:
        assert a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)


def _live_files(root) -> int:
    ds = Dataset.open(root)
    live = set(ds.scenes(columns=["array_shard"]).column(0).to_pylist())
    return sum(len(f) for g in live for _, _, f in os.walk(ds.layout.array_group(g)))


def test_compaction_keeps_every_array_bit_identical_and_cuts_files(store):
    before = _snapshot(Dataset.open(store))
    files = _live_files(store)
    out = compact(store, array_scenes=4)
    assert out["arrays_before"] == N_SCENES + 1 and out["arrays_after"] == 2
    ds = Dataset.open(store)
    assert {s[:2] for s in ds.scenes(columns=["array_shard"]).column(0).to_pylist()} == {"m-"}
    _assert_same(before, _snapshot(ds))
    assert _live_files(store) < files
    assert compact(store, array_scenes=4, prune_older_than=0)["pruned"] == N_SCENES + 1
    assert len(os.listdir(store / "arrays")) == 2
    _assert_same(before, _snapshot(Dataset.open(store)))


def test_dataset_opened_before_still_reads_after_compaction(store):
    ds = Dataset.open(store)
    gids = ds.grasps(columns=["grasp_id"]).column(0).to_pylist()
    before = {g: ds.grasp_arrays(g)["traj_world"] for g in gids}  # caches old groups' readers
    old_rows = ds.grasps(columns=["grasp_id", "array_shard", "array_row"]).to_pylist()
    compact(store, array_scenes=4)
    for g in gids:
        np.testing.assert_array_equal(ds.grasp_arrays(g)["traj_world"], before[g])
    # a reader that listed the index before the swap reads the old groups: they are kept,
    # even by a writer's orphan cleanup, until an explicit prune
    DatasetWriter(store, orphan_age_s=0).close()
    for r in old_rows[:20]:
        a = ds._arrays(r["array_shard"]).rows("traj_world", r["array_row"], r["array_row"] + 1)
        np.testing.assert_array_equal(a[0], before[r["grasp_id"]])


def test_compaction_twice_is_a_no_op(store):
    compact(store, array_scenes=4)
    listing = sorted(p.relative_to(store) for p in store.rglob("*"))
    again = compact(store, array_scenes=4)
    assert again["before"] == again["after"] == 1
    assert again["arrays_before"] == again["arrays_after"] == 2
    assert sorted(p.relative_to(store) for p in store.rglob("*")) == listing


def test_crash_before_the_index_swap_leaves_a_readable_store_and_a_rerun_completes(
    store, monkeypatch
):
    before = _snapshot(Dataset.open(store))

    def crash(name):
        raise KeyboardInterrupt("killed")

    monkeypatch.setattr(compact_mod, "_before_index_commit", crash)
    with pytest.raises(KeyboardInterrupt):
        compact(store, array_scenes=4)
    merged = sorted(p.name for p in (store / "arrays").glob("m-*.zarr"))
    assert len(merged) == 2  # the merged groups are written, the index not yet swapped
    ds = Dataset.open(store)
    assert {s[:2] for s in ds.scenes(columns=["array_shard"]).column(0).to_pylist()} != {"m-"}
    _assert_same(before, _snapshot(ds))
    DatasetWriter(store, orphan_age_s=0).close()  # cleanup spares merged and retired groups
    assert sorted(p.name for p in (store / "arrays").glob("m-*.zarr")) == merged
    monkeypatch.undo()
    out = compact(store, array_scenes=4)
    assert out["arrays_after"] == 2
    assert sorted(p.name for p in (store / "arrays").glob("m-*.zarr")) == merged
    _assert_same(before, _snapshot(Dataset.open(store)))


def test_crash_between_index_commits_resumes_into_the_same_groups(store, monkeypatch):
    before = _snapshot(Dataset.open(store))
    calls = []

    def crash_second(name):
        calls.append(name)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")

    monkeypatch.setattr(compact_mod, "_before_index_commit", crash_second)
    with pytest.raises(KeyboardInterrupt):
        compact(store, target_rows=30, array_scenes=4)
    ds = Dataset.open(store)
    shards = set(ds.scenes(columns=["array_shard"]).column(0).to_pylist())
    assert any(s.startswith("m-") for s in shards) and any(s.startswith("s-") for s in shards)
    _assert_same(before, _snapshot(ds))
    monkeypatch.undo()
    merged = sorted(p.name for p in (store / "arrays").glob("m-*.zarr"))
    compact(store, target_rows=30, array_scenes=4)
    assert sorted(p.name for p in (store / "arrays").glob("m-*.zarr")) == merged
    ds = Dataset.open(store)
    assert {s[:2] for s in ds.scenes(columns=["array_shard"]).column(0).to_pylist()} == {"m-"}
    _assert_same(before, _snapshot(ds))


def test_crash_while_writing_a_merged_group_leaves_only_a_temporary(store, monkeypatch):
    before = _snapshot(Dataset.open(store))
    real = arrays_mod._Appender.close
    seen = []

    def close(self):
        seen.append(1)
        if len(seen) == 5:
            raise KeyboardInterrupt("killed")
        real(self)

    monkeypatch.setattr(arrays_mod._Appender, "close", close)
    with pytest.raises(KeyboardInterrupt):
        compact(store, array_scenes=4)
    assert not list((store / "arrays").glob("m-*.zarr"))
    assert list((store / "arrays").glob("m-*.tmp-*"))
    _assert_same(before, _snapshot(Dataset.open(store)))
    monkeypatch.undo()
    assert compact(store, array_scenes=4)["arrays_after"] == 2
    assert not list((store / "arrays").glob("m-*.tmp-*"))
    _assert_same(before, _snapshot(Dataset.open(store)))


def _groups(root) -> list[str]:
    return sorted(p.name for p in (root / "arrays").glob("*.zarr"))


def test_bounded_compaction_prunes_each_batch_before_it_writes_the_next(store, monkeypatch):
    before = _snapshot(Dataset.open(store))
    seen = []
    real = compact_mod.merge_groups

    def spy(layout, members, progress=None):
        seen.append(_groups(store))
        return real(layout, members, progress)

    monkeypatch.setattr(compact_mod, "merge_groups", spy)
    out = compact(store, array_scenes=4, bounded=True, prune_older_than=0)
    assert len(seen) == 2 and out["arrays_after"] == 2 and out["pruned"] == N_SCENES + 1
    # when the second batch starts, the first batch's old groups are already gone
    first = set(seen[0]) - set(seen[1])
    assert len(first) >= 2 and sum(g.startswith("m-") for g in seen[1]) == 1
    assert len(_groups(store)) == 2
    _assert_same(before, _snapshot(Dataset.open(store)))
    listing = sorted(p.relative_to(store) for p in store.rglob("*"))
    again = compact(store, array_scenes=4, bounded=True, prune_older_than=0)
    assert again["arrays_after"] == 2 and again["pruned"] == 0
    assert sorted(p.relative_to(store) for p in store.rglob("*")) == listing


def test_bounded_compaction_killed_after_a_batch_resumes_from_the_next(store, monkeypatch):
    before = _snapshot(Dataset.open(store))
    real, calls = compact_mod.merge_groups, []

    def crash_second(layout, members, progress=None):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt("killed")
        return real(layout, members, progress)

    monkeypatch.setattr(compact_mod, "merge_groups", crash_second)
    with pytest.raises(KeyboardInterrupt):
        compact(store, array_scenes=4, bounded=True, prune_older_than=0)
    ds = Dataset.open(store)
    shards = set(ds.scenes(columns=["array_shard"]).column(0).to_pylist())
    assert sum(s.startswith("m-") for s in shards) == 1  # the first batch is swapped in
    _assert_same(before, _snapshot(ds))
    monkeypatch.undo()
    assert compact(store, array_scenes=4, bounded=True, prune_older_than=0)["arrays_after"] == 2
    assert len(_groups(store)) == 2
    _assert_same(before, _snapshot(Dataset.open(store)))


def test_prune_keeps_recently_retired_groups(store):
    compact(store, array_scenes=4)
    assert compact(store, array_scenes=4, prune_older_than=3600)["pruned"] == 0
    assert len(list((store / "arrays").glob("s-*.zarr"))) == N_SCENES


def test_appending_after_compaction_merges_the_new_scenes_next_time(store):
    compact(store, array_scenes=4)
    w = DatasetWriter(store, orphan_age_s=0)
    for i in range(20, 23):
        w.write_scene(**_scene(i))
    w.close()
    before = _snapshot(Dataset.open(store))
    out = compact(store, array_scenes=4)
    assert out["arrays_before"] == 5 and out["arrays_after"] == 3
    assert {
        s[:2] for s in Dataset.open(store).scenes(columns=["array_shard"]).column(0).to_pylist()
    } == {"m-"}
    _assert_same(before, _snapshot(Dataset.open(store)))


def test_a_group_with_inconsistent_arrays_is_refused_naming_it(store):
    import zarr

    ds = Dataset.open(store)
    shard = ds.scenes(columns=["array_shard"], limit=1).column(0)[0].as_py()
    g = zarr.open_group(store=str(ds.layout.array_group(shard)), mode="a", zarr_format=3)
    g["traj_cam"].resize((1, *g["traj_cam"].shape[1:]))
    with pytest.raises(DatasetError, match=f"{shard}.zarr: traj_cam has 1 rows"):
        compact(store, array_scenes=100)
    assert not (store / "index" / ".compact.lock").exists()


def test_a_stale_lock_of_a_dead_process_is_taken_over(store):
    (store / "index" / ".compact.lock").write_text(f"{os.uname().nodename}:999999999")
    assert compact(store, array_scenes=4)["arrays_after"] == 2
    (store / "index" / ".compact.lock").write_text(f"{os.uname().nodename}:{os.getpid()}")
    with pytest.raises(DatasetError, match="another compaction is running"):
        compact(store)
