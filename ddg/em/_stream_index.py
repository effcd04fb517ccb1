"""The compact in-memory index a :class:`~ddg.em.StoreStream` trains from.

Per grasp (about 75 bytes, 44 of them the policy's string tags): id, scene, row in the scene's
arrays, stored view, type, outcome and gm codes. Per scene: its array shard, first view and
grasp rows, and its kept views (pose float64, intrinsics code: about 150 bytes a view). Nothing
else of the store is read until a block is opened. The grasps and scenes indexes are read in
pages by id, so neither table is ever held whole (2.4M grasps rows with their strings are
~100 MB in Arrow).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from ddg.em._sources import OUTCOMES, SampleTags
from ddg.errors import DatasetError, known

__all__ = ["StoreIndex"]

_PAGE = 1 << 18
"""Grasps index rows per query."""
_SCENE_PAGE = 4096
"""Scenes index rows per query (each holds its views' poses)."""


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
            self._read_grasps(ds, where)
            self._read_scenes(ds)
        self._locate()
        if needs_cloud and not self.has_cloud.all():
            s = int(np.flatnonzero(~self.has_cloud)[0])
            raise DatasetError(f"{root}: scene {self.scene_id[s]} has no stored clouds; EM-G "
                               "needs them (ddg generate --cloud-voxel > 0)")  # fmt: skip
        self._choose_views(max_views, seed)
        self._tags: SampleTags | None = None

    def _read_grasps(self, ds, where: str | None) -> None:
        from ddg.data._where import where_sql

        cond = where_sql(where, ds.query.columns("grasps"))
        cols = ["grasp_id", "view_id", "grasp_type", "outcome", "gm"]
        parts: list[dict] = []
        self.gm_names: list[str] = []
        last = -1
        while True:
            t = ds.query.select("grasps", columns=cols, limit=_PAGE, order_by="grasp_id",
                                raw_where=f"({cond}) AND grasp_id > {last}")  # fmt: skip
            if t.num_rows:
                parts.append(self._grasp_page(t))
                last = int(parts[-1]["gid"][-1])
            if t.num_rows < _PAGE:
                break
        if not parts:
            raise DatasetError(f"{self.root}: no grasps match {where!r}; nothing to train on")
        cat = lambda k: np.concatenate([p[k] for p in parts])  # noqa: E731
        self.gid, self.view_id, self.type = cat("gid"), cat("view_id"), cat("type")
        self.outcome, self.gm = cat("outcome"), cat("gm")
        self.label = (self.outcome == OUTCOMES.index("success")).astype(np.int8)

    def _grasp_page(self, t: pa.Table) -> dict:
        outcome = pc.index_in(t["outcome"], value_set=pa.array(OUTCOMES))
        if outcome.null_count:
            bad = pc.unique(pc.filter(t["outcome"], pc.is_null(outcome))).to_pylist()
            raise DatasetError(
                f"{self.root}: unknown outcome(s) {known(map(str, bad))}; known: {known(OUTCOMES)}"
            )
        gm = pc.dictionary_encode(pc.utf8_lower(pc.fill_null(t["gm"], "")).combine_chunks())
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
        pages: list[dict] = []
        last, top = int(want[0]) - 1, int(want[-1])
        while True:
            cond = f"scene_index > {last} AND scene_index <= {top}"
            t = ds.query.select("scenes", columns=cols, limit=_SCENE_PAGE, order_by="scene_index",
                                raw_where=cond)  # fmt: skip
            if t.num_rows:
                last = int(t["scene_index"][-1].as_py())
                keep = np.isin(t["scene_index"].to_numpy(), want)
                pages.append(_scene_page(t.filter(pa.array(keep))))
            if t.num_rows < _SCENE_PAGE:
                break
        cat = lambda k: np.concatenate([p[k] for p in pages])  # noqa: E731
        self.scene_index = cat("scene_index")
        self.scene_id = [s for p in pages for s in p["scene_id"]]
        names = [s for p in pages for s in p["shard"]]
        self.shard_names = sorted(set(names))
        code = {n: i for i, n in enumerate(self.shard_names)}
        self.scene_shard = np.asarray([code[n] for n in names], np.int32)
        self.view_row, self.grasp_row = cat("view_row"), cat("grasp_row")
        self.n_grasps_of, self.has_cloud = cat("n_grasps"), cat("has_cloud")
        n_views = cat("n_views")
        self.view_start = np.concatenate([[0], np.cumsum(n_views)]).astype(np.int64)
        self.view_scene = np.repeat(np.arange(len(n_views), dtype=np.int32), n_views)
        self.vid = cat("vid")
        self.T = cat("T").reshape(-1, 4, 4)
        uniq, code_v = np.unique(cat("intr").reshape(-1, 8), axis=0, return_inverse=True)
        self.intr_code = code_v.reshape(-1).astype(np.int32)
        self.intrinsics = [Intrinsics(int(k[0]), int(k[1]), *(float(v) for v in k[2:]))
                           for k in uniq]  # fmt: skip

    def _locate(self) -> None:
        """Each grasp's scene, its row in the scene's arrays and its stored view's row."""
        from ddg.data._schema import GRASP_BITS

        s_idx = self.gid >> GRASP_BITS
        pos = np.minimum(np.searchsorted(self.scene_index, s_idx), len(self.scene_index) - 1)
        lost = self.scene_index[pos] != s_idx
        if lost.any():
            raise DatasetError(f"{self.root}: grasp {int(self.gid[lost][0])} has no scene row "
                               f"(scene index {int(s_idx[lost][0])})")  # fmt: skip
        self.scene = pos.astype(np.int32)
        self.k = (self.gid & ((1 << GRASP_BITS) - 1)).astype(np.int32)
        over = self.k >= self.n_grasps_of[self.scene]
        if over.any():
            s = int(self.scene[over][0])
            raise DatasetError(f"{self.root}: scene {self.scene_id[s]} holds "
                               f"{int(self.n_grasps_of[s])} grasps but the index names grasp "
                               f"{int(self.gid[over][0])}")  # fmt: skip
        key_v = (self.view_scene.astype(np.int64) << 32) | self.vid.astype(np.int64)
        srt = np.argsort(key_v, kind="stable")
        key_g = (self.scene.astype(np.int64) << 32) | self.view_id.astype(np.int64)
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
                f"{int(self.view_id[i])}, not among its kept views {kept}"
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


def _scene_page(t: pa.Table) -> dict:
    def flat(name: str, depth: int) -> np.ndarray:
        a = t[name].combine_chunks()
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
