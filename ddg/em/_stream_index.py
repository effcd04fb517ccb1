"""The compact in-memory index a :class:`~ddg.em.StoreStream` trains from.

Per grasp (about 63 bytes, 44 of them the policy's string tags): id, scene, stored view's row,
type, outcome and gm codes. Per scene: its array shard, first view and grasp rows, and its kept
views (pose float64, intrinsics code: about 140 bytes a view). Nothing else of the store is
read until a block is opened.

Both indexes are read as streamed DuckDB results (Arrow batches of ``_BATCH`` rows, reduced to
numpy codes as they come) and sorted in numpy afterwards: an ``ORDER BY`` would make DuckDB
materialise the whole result, and paging with ``LIMIT`` decodes the nested view columns of a
whole row group once per page (70 MB transient for 2,000 scenes, 10x that for the paper's 24k).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ddg.em._sources import OUTCOMES, SampleTags
from ddg.errors import ConfigError, DatasetError, known

__all__ = ["StoreIndex"]

_BATCH = 1 << 16
"""Index rows per streamed Arrow batch."""


def _stream(ds, kind: str, columns: list[str], cond: str) -> Iterator[pa.RecordBatch]:
    """Rows of the ``kind`` index matching ``cond`` (validated SQL), batch by batch, unordered."""
    import duckdb

    from ddg.data._where import sql_literal

    files = ds.query.files(kind)
    if not files:
        return
    src = f"read_parquet([{', '.join(sql_literal(f) for f in files)}], union_by_name = true)"
    sel = ", ".join(f'"{c}"' for c in columns)
    try:
        yield from ds.query.con.sql(f"SELECT {sel} FROM {src} WHERE {cond}").to_arrow_reader(_BATCH)
    except duckdb.IOException as exc:  # a compaction removed a file while we read
        raise DatasetError(f"cannot read the {kind} index of {ds.root}: {exc}; retry") from exc
    except duckdb.Error as exc:
        raise ConfigError(f"query over the {kind} index failed: {exc}") from exc


class StoreIndex:
    """Grasps of ``root`` matching ``where`` and their scenes, as flat numpy arrays.

    ``views`` "paired" requires every grasp's stored view to be a kept view of its scene (one
    DatasetError naming the first that is not); ``max_views`` (with "all") chooses that many
    views per scene from ``seed``, scenes by index, one ``rng.permutation`` each: the draw of
    ``emg_samples``, so both paths pair a grasp with the same views. ``needs_cloud``: every
    scene must have stored clouds.
    """

    def __init__(self, root: Path, where: str | None, views: str, max_views: int | None,
                 seed: int, needs_cloud: bool) -> None:  # fmt: skip
        from ddg.data import Dataset

        self.root = root
        self.views = views
        with Dataset.open(root) as ds:
            view_id = self._read_grasps(ds, where)
            self._read_scenes(ds)
        self._locate(view_id)
        if needs_cloud and not self.has_cloud.all():
            s = int(np.flatnonzero(~self.has_cloud)[0])
            raise DatasetError(f"{root}: scene {self.scene_id[s]} has no stored clouds; EM-G "
                               "needs them (ddg generate --cloud-voxel > 0)")  # fmt: skip
        self._choose_views(max_views, seed)
        self._tags: SampleTags | None = None

    def _read_grasps(self, ds, where: str | None) -> np.ndarray:
        """Reads the grasps in id order; returns their stored view ids (only _locate needs them)."""
        from ddg.data._where import where_sql

        cond = where_sql(where, ds.query.columns("grasps"))
        cols = ["grasp_id", "view_id", "grasp_type", "outcome", "gm"]
        self.gm_names: list[str] = []
        parts = [self._grasp_batch(b) for b in _stream(ds, "grasps", cols, cond) if b.num_rows]
        if not parts:
            raise DatasetError(f"{self.root}: no grasps match {where!r}; nothing to train on")
        gid = np.concatenate([p["gid"] for p in parts])
        order = np.argsort(gid, kind="stable")
        cat = lambda k: np.concatenate([p[k] for p in parts])[order]  # noqa: E731
        self.gid, self.type, self.outcome, self.gm = (
            gid[order],
            cat("type"),
            cat("outcome"),
            cat("gm"),
        )
        return cat("view_id")

    def _grasp_batch(self, t: pa.RecordBatch) -> dict:
        outcome = pc.index_in(t["outcome"], value_set=pa.array(OUTCOMES))
        if outcome.null_count:
            bad = pc.unique(pc.filter(t["outcome"], pc.is_null(outcome))).to_pylist()
            raise DatasetError(
                f"{self.root}: unknown outcome(s) {known(map(str, bad))}; known: {known(OUTCOMES)}"
            )
        gm = pc.dictionary_encode(pc.utf8_lower(pc.fill_null(t["gm"], "")))
        lut = []
        for name in gm.dictionary.to_pylist():
            if name not in self.gm_names:
                self.gm_names.append(name)
            lut.append(self.gm_names.index(name))
        return {
            "gid": t["grasp_id"].to_numpy().astype(np.int64),
            "view_id": pc.fill_null(t["view_id"], -1).to_numpy().astype(np.int32),
            "type": t["grasp_type"].to_numpy().astype(np.int8),
            "outcome": outcome.to_numpy().astype(np.int8),
            "gm": np.asarray(lut, np.int8)[gm.indices.to_numpy(zero_copy_only=False)],
        }

    def _read_scenes(self, ds) -> None:
        from ddg.data._schema import GRASP_BITS
        from ddg.sensing import Intrinsics

        want = np.unique(self.gid >> GRASP_BITS)
        cols = ["scene_index", "scene_id", "array_shard", "view_row", "grasp_row", "n_grasps",
                "has_cloud", "view_ids", "view_T_world_cam", "view_intrinsics"]  # fmt: skip
        cond = f"scene_index BETWEEN {int(want[0])} AND {int(want[-1])}"
        pages = []
        for t in _stream(ds, "scenes", cols, cond):
            keep = np.isin(t["scene_index"].to_numpy(), want)
            if keep.any():
                pages.append(_scene_batch(t.filter(pa.array(keep))))
        cat = lambda k: np.concatenate([p[k] for p in pages])  # noqa: E731
        index = cat("scene_index")
        order = np.argsort(index, kind="stable")  # scenes by index, their views with them
        n_views = cat("n_views")
        start = np.concatenate([[0], np.cumsum(n_views)[:-1]])[order]
        n_views = n_views[order]
        first = np.repeat(np.cumsum(n_views) - n_views, n_views)
        rows = np.repeat(start, n_views) + np.arange(int(n_views.sum())) - first
        self.scene_index = index[order]
        self.scene_id = [s for p in pages for s in p["scene_id"]]
        self.scene_id = [self.scene_id[i] for i in order.tolist()]
        names = [s for p in pages for s in p["shard"]]
        self.shard_names = sorted(set(names))
        code = {n: i for i, n in enumerate(self.shard_names)}
        self.scene_shard = np.asarray([code[n] for n in names], np.int32)[order]
        self.view_row, self.grasp_row = cat("view_row")[order], cat("grasp_row")[order]
        self.n_grasps_of, self.has_cloud = cat("n_grasps")[order], cat("has_cloud")[order]
        self.view_start = np.concatenate([[0], np.cumsum(n_views)]).astype(np.int64)
        self.view_scene = np.repeat(np.arange(len(n_views), dtype=np.int32), n_views)
        self.vid = cat("vid")[rows]
        self.T = cat("T").reshape(-1, 4, 4)[rows]
        uniq, code_v = np.unique(cat("intr").reshape(-1, 8)[rows], axis=0, return_inverse=True)
        self.intr_code = code_v.reshape(-1).astype(np.int32)
        self.intrinsics = [Intrinsics(int(k[0]), int(k[1]), *(float(v) for v in k[2:]))
                           for k in uniq]  # fmt: skip

    def _locate(self, view_id: np.ndarray) -> None:
        """Each grasp's scene and its stored view's row (``view_id``: its stored view ids)."""
        from ddg.data._schema import GRASP_BITS

        s_idx = self.gid >> GRASP_BITS
        pos = np.minimum(np.searchsorted(self.scene_index, s_idx), len(self.scene_index) - 1)
        lost = self.scene_index[pos] != s_idx
        if lost.any():
            raise DatasetError(f"{self.root}: grasp {int(self.gid[lost][0])} has no scene row "
                               f"(scene index {int(s_idx[lost][0])})")  # fmt: skip
        self.scene = pos.astype(np.int32)
        over = self.row_in_scene(np.arange(len(self.gid))) >= self.n_grasps_of[self.scene]
        if over.any():
            s = int(self.scene[over][0])
            raise DatasetError(f"{self.root}: scene {self.scene_id[s]} holds "
                               f"{int(self.n_grasps_of[s])} grasps but the index names grasp "
                               f"{int(self.gid[over][0])}")  # fmt: skip
        key_v = (self.view_scene.astype(np.int64) << 32) | self.vid.astype(np.int64)
        srt = np.argsort(key_v, kind="stable")
        key_g = (self.scene.astype(np.int64) << 32) | view_id.astype(np.int64)
        if len(srt):
            at = np.minimum(np.searchsorted(key_v[srt], key_g), len(srt) - 1)
            found = key_v[srt][at] == key_g
        else:
            at, found = np.zeros(len(key_g), np.int64), np.zeros(len(key_g), bool)
        if self.views == "paired" and not found.all():
            i = int(np.flatnonzero(~found)[0])
            s = int(self.scene[i])
            kept = self.vid[self.view_start[s] : self.view_start[s + 1]].tolist()
            raise DatasetError(
                f"scene {self.scene_id[s]}: grasp {int(self.gid[i])} names view "
                f"{int(view_id[i])}, not among its kept views {kept}"
            )
        self.gview = np.where(found, srt[at], -1).astype(np.int32)

    def _choose_views(self, max_views: int | None, seed: int) -> None:
        n_views = np.diff(self.view_start)
        if self.views == "paired" or max_views is None:
            self.pick_start = self.view_start.copy()
            self.pick = np.arange(self.view_start[-1], dtype=np.int64)
        else:
            rng = np.random.default_rng(seed)
            picks = [self.view_start[s] + np.sort(rng.permutation(int(n))[:max_views])
                     for s, n in enumerate(n_views.tolist())]  # fmt: skip
            self.pick = np.concatenate(picks).astype(np.int64)
            self.pick_start = np.concatenate([[0], np.cumsum([len(p) for p in picks])])
        self.pairs_per_scene = np.diff(self.pick_start)

    def row_in_scene(self, rows: np.ndarray) -> np.ndarray:
        """(M,) int64 place of index rows ``rows`` among their scene's grasps (from the id)."""
        from ddg.data._schema import GRASP_BITS

        return self.gid[rows] & ((1 << GRASP_BITS) - 1)

    def label(self, rows: np.ndarray) -> np.ndarray:
        """(M,) int64 labels of index rows ``rows``: 1 success, 0 failure or collided."""
        return (self.outcome[rows] == OUTCOMES.index("success")).astype(np.int64)

    @property
    def tags(self) -> SampleTags:
        """(N,) per-grasp tags for the sampling policy (made on first use, then kept)."""
        if self._tags is None:
            gm = np.asarray(self.gm_names, dtype=str)[self.gm]
            self._tags = SampleTags(np.asarray(OUTCOMES)[self.outcome], gm)
        return self._tags

    @property
    def nbytes(self) -> int:
        """Bytes of the index's arrays (the per-grasp tags included once made)."""
        n = sum(v.nbytes for v in vars(self).values() if isinstance(v, np.ndarray))
        if self._tags is not None:
            n += self._tags.outcome.nbytes + self._tags.gm.nbytes
        return int(n)

    @property
    def n_pairs(self) -> int:
        """(grasp, view) pairs before balancing."""
        if self.views == "paired":
            return len(self.gid)
        return int(self.pairs_per_scene[self.scene].sum())


def _scene_batch(t: pa.RecordBatch) -> dict:
    def flat(name: str, depth: int) -> np.ndarray:
        a = t[name]
        for _ in range(depth):
            a = a.flatten()
        return a.to_numpy()

    return {
        "scene_index": t["scene_index"].to_numpy().astype(np.int64),
        "scene_id": t["scene_id"].to_pylist(),
        "shard": t["array_shard"].to_pylist(),
        "view_row": pc.fill_null(t["view_row"], 0).to_numpy().astype(np.int64),
        "grasp_row": pc.fill_null(t["grasp_row"], 0).to_numpy().astype(np.int64),
        "n_grasps": t["n_grasps"].to_numpy().astype(np.int64),
        "has_cloud": pc.fill_null(t["has_cloud"], False).to_numpy(zero_copy_only=False),
        "n_views": pc.list_value_length(t["view_ids"]).fill_null(0).to_numpy().astype(np.int64),
        "vid": flat("view_ids", 1).astype(np.int32),
        "T": flat("view_T_world_cam", 2).astype(np.float64),
        "intr": flat("view_intrinsics", 2).astype(np.float64),
    }
