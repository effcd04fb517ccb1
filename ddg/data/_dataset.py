"""The store facade: ``Dataset.open(root)`` over lazy index queries and lazy shard arrays.

On-disk layout (format version 1)::

    <root>/
      meta/info.json             format + version, hand (name, joint names, waypoint_dim),
                                 counts, generation parameters, splits (object ids per split)
      meta/objects.parquet       object_id, class, split, source ("library" | "files"), mesh_path
      index/scenes/<shard>.parquet   one row per scene (SCENES_SCHEMA); its presence is the
                                     shard's commit marker
      index/grasps/<shard>.parquet   one row per grasp (GRASPS_SCHEMA), sorted by grasp_id
      index/merged/<m-…>.json    the shards a merged shard replaced (``compact``)
      index/retired/<m-…>.json   the array groups a merged array group replaced, and when
                                 the index stopped pointing at them (pruned only on request)
      arrays/<shard>.zarr/       zarr v3 group: traj_world, traj_cam (G, 10, 27) float32;
                                 depth (V, 224, 224) uint16 DDG-encoded; em (V, 224, 224, 3)
                                 float16 (optional); cloud_points + cloud_offsets (ragged);
                                 rec_* trial recordings (ragged, float32)
      objects/<id>/              mesh + convex parts of non-library objects (library objects
                                 are regenerated from ``ddg.objects`` by id)

Shard names: ``s-<hash>`` one scene, ``b-<hash>`` a bulk batch, ``m-<hash>`` a merge (an
``arrays/m-*.zarr`` holds thousands of scenes, its arrays zarr-sharded: few files, small
chunks). Index rows point at arrays through ``array_shard`` / ``array_row`` (grasps) and
``view_row`` (scenes).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ddg.data import _layout as lay
from ddg.data._arrays import ShardArrays, TrialRecording
from ddg.data._compact import compact as _compact
from ddg.data._index import IndexQuery
from ddg.data._locate import RowLocator
from ddg.data._schema import GRASP_BITS, GRASP_COLUMNS, GRASPS_SCHEMA, SCENES_SCHEMA
from ddg.errors import ConfigError, DatasetError
from ddg.sensing import Intrinsics, View

__all__ = ["Dataset"]

_MODES = ("r", "a")


def views_of(row: dict) -> list[View]:
    """The kept views of a scenes-index row, in stored order."""
    out = []
    for vid, T, k in zip(
        row["view_ids"] or [],
        row["view_T_world_cam"] or [],
        row["view_intrinsics"] or [],
        strict=True,
    ):
        intr = Intrinsics(int(k[0]), int(k[1]), *(float(v) for v in k[2:]))
        out.append(View(np.asarray(T, np.float64).reshape(4, 4), intr, int(vid)))
    return out


class Dataset:
    """A native ddg store; see the module docstring for its layout.

    Open with :meth:`open` (``mode="r"`` read-only, ``"a"`` append) or :meth:`create`.
    Readers are created on first use; queries filter the Parquet index (DuckDB, filters
    pushed into the scan) before any array is touched, and array reads fetch only the
    slices asked for.
    """

    def __init__(self, root: Path, mode: str, writer_kwargs: dict | None = None) -> None:
        self.root = root
        self.mode = mode
        self.layout = lay.Layout(root)
        self._info: dict | None = lay.read_info(root)
        self._query: IndexQuery | None = None
        self._writer = None
        self._writer_kwargs = writer_kwargs or {}
        self._shards: dict[str, ShardArrays] = {}
        self._locator = RowLocator(lambda kind: self.query.files(kind))

    @classmethod
    def open(cls, root: str | os.PathLike, mode: str = "r") -> Dataset:
        """Open an existing store; a missing one or a newer format is a DatasetError."""
        if mode not in _MODES:
            raise ConfigError(f"mode must be one of {', '.join(_MODES)}; got {mode!r}")
        return cls(Path(root), mode)

    @classmethod
    def create(cls, root: str | os.PathLike, **writer_kwargs) -> Dataset:
        """Create a new store (or append to one): ``DatasetWriter`` keyword arguments."""
        from ddg.data._writer import DatasetWriter

        writer = DatasetWriter(root, **writer_kwargs)
        ds = cls(Path(root), "a")
        ds._writer = writer
        return ds

    # -- lazy parts --------------------------------------------------------------------------

    @property
    def info(self) -> dict:
        """``meta/info.json`` (counts there are as of the last writer close)."""
        if self._info is None:
            self._info = lay.read_info(self.root)
        return self._info

    @property
    def query(self) -> IndexQuery:
        if self._query is None:
            self._query = IndexQuery(self.layout)
        return self._query

    @property
    def writer(self):
        """The store's DatasetWriter; DatasetError when the store was opened read-only."""
        if self.mode != "a":
            raise DatasetError(
                f"store {self.root} is open read-only (mode='r'); open it with mode='a' to write"
            )
        if self._writer is None:
            from ddg.data._writer import DatasetWriter

            self._writer = DatasetWriter(self.root, **self._writer_kwargs)
        return self._writer

    def _arrays(self, shard: str) -> ShardArrays:
        if shard not in self._shards:
            self._shards[shard] = ShardArrays(self.layout.array_group(shard))
        return self._shards[shard]

    # -- writing (mode "a") ------------------------------------------------------------------

    def write_scene(self, *args, **kwargs) -> np.ndarray:
        """See :meth:`DatasetWriter.write_scene`."""
        return self.writer.write_scene(*args, **kwargs)

    def has_scene(self, scene_id: str) -> bool:
        return self.count_scenes(f"scene_id = '{scene_id.replace(chr(39), chr(39) * 2)}'") > 0

    def compact(self, target_rows: int = 1_000_000, **kwargs) -> dict:
        """Merge small index shards and array groups (keyword arguments and protocol:
        :func:`ddg.data.compact`); needs mode ``"a"``. Array handles opened before stay
        valid: the groups they read are kept until an explicit prune."""
        self.writer  # noqa: B018 - raises on a read-only store
        return _compact(self.root, target_rows, **kwargs)

    # -- index queries -----------------------------------------------------------------------

    def grasps(self, where=None, columns=None, limit=None, offset=0, order_by=None) -> pa.Table:
        """Grasps rows matching a SQL filter over the grasps columns, as a pyarrow Table."""
        return self.query.select("grasps", where, columns, limit, offset, order_by)

    def scenes(self, where=None, columns=None, limit=None, offset=0, order_by=None) -> pa.Table:
        """Scene rows matching a SQL filter over the scenes columns, as a pyarrow Table."""
        return self.query.select("scenes", where, columns, limit, offset, order_by)

    def count(self, where: str | None = None) -> int:
        """Number of grasps matching ``where`` (SQL over the grasps columns)."""
        return self.query.count("grasps", where)

    def count_scenes(self, where: str | None = None) -> int:
        return self.query.count("scenes", where)

    def objects(self) -> pa.Table:
        path = self.layout.meta / "objects.parquet"
        if not path.is_file():
            raise DatasetError(f"{path} is missing")
        return pq.read_table(path)

    def stats(self, group_by=("gm", "split"), where: str | None = None) -> list[dict]:
        """The paper's table "Statistics of the simulated data sets"; see :func:`ddg.data.stats`."""
        from ddg.data._stats import stats

        return stats(self, group_by=group_by, where=where)

    # -- arrays ------------------------------------------------------------------------------

    def _scene_row(self, scene_id: str) -> dict:
        t = self.query.select("scenes", raw_where="scene_id = $1", params=[scene_id])
        if t.num_rows == 0:
            raise DatasetError(f"no scene {scene_id!r} in {self.root}")
        return t.slice(0, 1).to_pylist()[0]

    def grasp_arrays(self, grasp_id: int) -> dict:
        """One grasp's arrays, reading only its slices.

        Returns ``traj_world`` / ``traj_cam`` (10, 7 + D) float32, ``depth`` (224, 224) uint16
        of the paired view (DDG encoding; None when the scene has no depth), ``view``
        (:class:`ddg.sensing.View`), ``recording`` (TrialRecording or None), ``row`` (the
        grasp's index row as a dict).

        Both index rows are point lookups (:mod:`ddg.data._locate`: one small row group each,
        DuckDB for an uncompacted store); the scene's row is found by ``scene_index`` =
        ``grasp_id >> GRASP_BITS``. The arrays are read directly (:mod:`ddg.data._chunks`).
        """
        gid = int(grasp_id)
        row = self._locator.row("grasps", "grasp_id", gid, GRASP_COLUMNS, GRASPS_SCHEMA)
        if row is NotImplemented:
            t = self.query.select("grasps", raw_where="grasp_id = $1", params=[gid])
            row = t.slice(0, 1).to_pylist()[0] if t.num_rows else None
        if row is None:
            raise DatasetError(f"no grasp {grasp_id} in {self.root}")
        cols = ["view_ids", "view_T_world_cam", "view_intrinsics", "view_row", "array_shard"]
        key = gid >> GRASP_BITS
        scene = self._locator.row(
            "scenes", "scene_index", key, cols, SCENES_SCHEMA, also=("scene_id", row["scene_id"])
        )
        if scene is NotImplemented:
            t = self.query.select(
                "scenes",
                columns=cols,
                raw_where="scene_index = $1 AND scene_id = $2",
                params=[key, row["scene_id"]],
            )
            scene = t.slice(0, 1).to_pylist()[0] if t.num_rows else None
        if scene is None:  # a scene written with an explicit, unrelated scene_index
            srow = self._scene_row(row["scene_id"])
            scene = {k: srow[k] for k in cols}
        shard = self._arrays(row["array_shard"])
        r = int(row["array_row"])
        out = {"row": row, "depth": None, "view": None}
        k = None
        if row["view_id"] in (scene["view_ids"] or []):
            k = scene["view_ids"].index(row["view_id"])
            out["view"] = views_of(scene)[k]
        out["traj_world"] = shard.rows("traj_world", r, r + 1)[0]
        out["traj_cam"] = shard.rows("traj_cam", r, r + 1)[0]
        if k is not None:
            v = int(scene["view_row"]) + k
            depth = self._arrays(scene["array_shard"]).rows("depth", v, v + 1)
            out["depth"] = None if depth is None else depth[0]
        out["recording"] = shard.recording(
            (
                row["rec_frame_start"] or 0,
                row["rec_frames"] or 0,
                row["rec_contact_start"] or 0,
                row["rec_contacts"] or 0,
            )
        )
        return out

    def scene_recordings(self, scene_id: str) -> dict[int, TrialRecording | None]:
        """grasp_id → the stored trial recording (None: not recorded) of every grasp of a
        scene, in one index query and one read per array (:meth:`grasp_arrays` per grasp
        costs two queries and 13 reads each)."""
        t = self.query.select("grasps", raw_where="scene_id = $1", params=[scene_id],
                              columns=["grasp_id", "array_shard", "rec_frame_start",
                                       "rec_frames", "rec_contact_start", "rec_contacts"],
                              order_by="grasp_id")  # fmt: skip
        if t.num_rows == 0:
            raise DatasetError(f"no grasps of scene {scene_id!r} in {self.root}")
        rows = t.to_pylist()
        out: dict[int, TrialRecording | None] = {}
        for shard in dict.fromkeys(r["array_shard"] for r in rows):
            mine = [r for r in rows if r["array_shard"] == shard]
            spans = [(r["rec_frame_start"] or 0, r["rec_frames"] or 0, r["rec_contact_start"] or 0,
                      r["rec_contacts"] or 0) for r in mine]  # fmt: skip
            recs = self._arrays(shard).recordings(spans)
            out.update({int(r["grasp_id"]): rec for r, rec in zip(mine, recs, strict=True)})
        return out

    def scene_arrays(self, scene_id: str) -> dict:
        """A scene's arrays: ``views`` (V Views), ``depth`` (V, 224, 224) uint16, ``em``
        (V, 224, 224, 3) float16 or None, ``clouds`` (V arrays (P_i, 3)) or None,
        ``grasp_ids`` (G,), ``traj_world`` / ``traj_cam`` (G, 10, 7 + D) float32, ``row``."""
        row = self._scene_row(scene_id)
        shard = self._arrays(row["array_shard"])
        v0, nv = int(row["view_row"]), int(row["n_views"])
        g0, ng = int(row["grasp_row"]), int(row["n_grasps"])
        clouds = None
        if row["has_cloud"]:
            off = shard.rows("cloud_offsets", v0, v0 + nv + 1)
            pts = shard.rows("cloud_points", int(off[0]), int(off[-1]))
            clouds = [pts[a - off[0] : b - off[0]] for a, b in zip(off[:-1], off[1:], strict=True)]
        out = {
            "row": row,
            "views": views_of(row),
            "depth": shard.rows("depth", v0, v0 + nv),
            "em": shard.rows("em", v0, v0 + nv) if row["has_em"] else None,
            "clouds": clouds,
            "grasp_ids": (np.int64(row["scene_index"]) << GRASP_BITS) + np.arange(ng),
            "traj_world": shard.rows("traj_world", g0, g0 + ng),
            "traj_cam": shard.rows("traj_cam", g0, g0 + ng),
        }
        missing = [k for k in ("depth", "traj_world", "traj_cam") if out[k] is None]
        if missing:
            raise DatasetError(
                f"scene {scene_id}: its array group {shard.path} lacks {', '.join(missing)} "
                "(the store is damaged; other scenes are unaffected)"
            )
        return out

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._query is not None:
            self._query.close()
        self._shards.clear()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, mode={self.mode!r})"
