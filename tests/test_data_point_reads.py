"""The fast point reads of one grasp: direct chunk reads (``ddg.data._chunks``) equal zarr's,
and index point lookups (``ddg.data._locate``) equal DuckDB's, before and after compaction."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import zarr

from ddg.data import Dataset, DatasetWriter, compact
from ddg.data import _locate as locate_mod
from ddg.data._chunks import RowReader
from ddg.data._schema import GRASP_BITS, GRASP_COLUMNS, GRASPS_SCHEMA, SCENES_SCHEMA
from ddg.data._synthetic import synthetic_batch, synthetic_scene


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """(per-scene store, the same store compacted)."""
    base = tmp_path_factory.mktemp("point")
    root = base / "scenes"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in range(6):
        kw = synthetic_scene(i, n_grasps=30 + 7 * i, n_views=2 + i % 3)
        if i % 2 == 0:
            rng = np.random.default_rng(i)
            kw["clouds"] = [rng.normal(size=(int(rng.integers(0, 50)), 3)) for _ in kw["views"]]
        w.write_scene(**kw)
    w.write_batch(*synthetic_batch(40, 2, mean_grasps=5))
    w.close()
    merged = base / "merged"
    shutil.copytree(root, merged)
    compact(merged)
    return root, merged


def _groups(root):
    return sorted((root / "arrays").glob("*.zarr"))


def _compare_all_arrays(root, rng) -> int:
    n = 0
    for group in _groups(root):
        g = zarr.open_group(str(group), mode="r")
        for name in sorted(g.array_keys()):
            a = g[name]
            r = RowReader.open(group / name)
            assert r is not None, f"{group.name}/{name} is not in the store's layout"
            size = a.shape[0]
            cuts = [(0, size), (0, 0), (size, size + 5), (max(0, size - 3), size + 10)]
            cuts += [tuple(sorted(rng.integers(0, size + 1, 2).tolist())) for _ in range(6)]
            for lo, hi in cuts:
                want = np.asarray(a[lo:hi])
                got = r.rows(lo, hi)
                assert got.dtype == want.dtype and got.shape == want.shape, (name, lo, hi)
                assert np.array_equal(got, want), (group.name, name, lo, hi)
                n += 1
    return n


def test_direct_reads_equal_zarr_on_per_scene_and_sharded_groups(stores):
    rng = np.random.default_rng(0)
    root, merged = stores
    assert _compare_all_arrays(root, rng) > 100
    assert any(g.name.startswith("m-") for g in _groups(merged))
    assert _compare_all_arrays(merged, rng) > 50


def test_missing_chunks_and_shards_read_as_the_fill_value(tmp_path):
    """zarr writes no chunk (and no shard) that is all fill value; those rows read as zeros."""
    g = zarr.open_group(str(tmp_path / "g.zarr"), mode="w", zarr_format=3)
    from ddg.data._arrays import CODEC

    data = np.zeros((40, 3), np.float32)
    data[5] = 1.0  # chunk 0 of shard 0 holds data; every other chunk and shard 2 is empty
    plain = g.create_array("plain", shape=data.shape, chunks=(4, 3), dtype="f4",
                           compressors=[CODEC], fill_value=0)  # fmt: skip
    plain[...] = data
    sharded = g.create_array("sharded", shape=data.shape, chunks=(4, 3), shards=(16, 3),
                             dtype="f4", compressors=[CODEC], fill_value=0)  # fmt: skip
    sharded[...] = data
    assert not (tmp_path / "g.zarr/sharded/c/2/0").exists()
    for name in ("plain", "sharded"):
        r = RowReader.open(tmp_path / "g.zarr" / name)
        assert r is not None
        assert np.array_equal(r.rows(0, 40), data) and np.array_equal(r.rows(3, 37), data[3:37])


def test_another_layout_is_left_to_zarr(tmp_path):
    g = zarr.open_group(str(tmp_path / "g.zarr"), mode="w", zarr_format=3)
    g.create_array("by_cols", shape=(10, 6), chunks=(10, 3), dtype="f4")  # split along axis 1
    g.create_array("no_blosc", shape=(10,), chunks=(5,), dtype="f4", compressors=None)
    assert RowReader.open(tmp_path / "g.zarr" / "by_cols") is None
    assert RowReader.open(tmp_path / "g.zarr" / "no_blosc") is None
    assert RowReader.open(tmp_path / "g.zarr" / "absent") is None


def _duck_row(ds, gid):
    return ds.query.select("grasps", raw_where="grasp_id = $1", params=[gid]).to_pylist()[0]


def test_index_lookups_equal_duckdb_rows(stores):
    cols = ["view_ids", "view_T_world_cam", "view_intrinsics", "view_row", "array_shard"]
    for root in stores:
        ds = Dataset.open(root)
        gids = ds.grasps(columns=["grasp_id"]).column(0).to_pylist()
        for gid in gids[:: max(1, len(gids) // 40)]:
            got = ds._locator.row("grasps", "grasp_id", gid, GRASP_COLUMNS, GRASPS_SCHEMA)
            assert got == _duck_row(ds, gid)
            sid = got["scene_id"]
            scene = ds._locator.row("scenes", "scene_index", gid >> GRASP_BITS, cols,
                                    SCENES_SCHEMA, also=("scene_id", sid))  # fmt: skip
            want = ds.scenes(f"scene_id = '{sid}'", columns=cols).to_pylist()[0]
            assert scene == want
        missing = max(gids) + 1
        assert ds._locator.row("grasps", "grasp_id", missing, GRASP_COLUMNS, GRASPS_SCHEMA) is None
        ds.close()


def test_compacted_index_has_small_row_groups(stores):
    _, merged = stores
    ds = Dataset.open(merged)
    for kind in ("grasps", "scenes"):
        for f in ds.query.files(kind):
            md = pq.ParquetFile(f).metadata
            assert (
                max(md.row_group(i).num_rows for i in range(md.num_row_groups))
                <= (locate_mod.INDEX_ROW_GROUP[kind])
            )
    ds.close()


def test_grasp_arrays_are_the_same_through_duckdb(stores, monkeypatch):
    """The fast path and the DuckDB path (too many index files) return the same grasp."""
    for root in stores:
        ds = Dataset.open(root)
        gids = ds.grasps(columns=["grasp_id"]).column(0).to_pylist()[::17]
        fast = [ds.grasp_arrays(g) for g in gids]
        monkeypatch.setattr(locate_mod, "MAX_FILES", 0)
        slow = [ds.grasp_arrays(g) for g in gids]
        monkeypatch.undo()
        for a, b in zip(fast, slow, strict=True):
            assert a["row"] == b["row"]
            for k in ("traj_world", "traj_cam", "depth"):
                assert (a[k] is None and b[k] is None) or np.array_equal(a[k], b[k])
            assert (a["recording"] is None) == (b["recording"] is None)
        ds.close()


def test_a_rewritten_index_file_is_read_again(stores, tmp_path):
    """A footer cached before a shard's file is rewritten (``write_scores``) is not reused."""
    _, merged = stores
    root = tmp_path / "s"
    shutil.copytree(merged, root)
    ds = Dataset.open(root)
    gid = ds.grasps(columns=["grasp_id"], limit=1).column(0)[0].as_py()
    assert ds.grasp_arrays(gid)["row"]["em1"] is None
    from ddg.data._scores import write_scores

    write_scores(root, "em1", np.array([gid]), np.array([0.25], np.float32))
    assert ds.grasp_arrays(gid)["row"]["em1"] == pytest.approx(0.25)
    ds.close()
