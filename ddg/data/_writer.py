"""Appending scenes to a native store, one atomic shard per scene (or per bulk batch)."""

from __future__ import annotations

import hashlib
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ddg.data import _layout as lay
from ddg.data._arrays import pack_recordings, write_shard_arrays
from ddg.data._frames import to_frame
from ddg.data._index import IndexQuery
from ddg.data._records import (
    GraspRecord,
    default_scene_index,
    depth_to_ddg,
    grasp_columns,
    scene_fields,
    view_columns,
)
from ddg.data._schema import GRASP_BITS, GRASPS_SCHEMA, OBJECTS_SCHEMA, SCENES_SCHEMA
from ddg.errors import ConfigError, DatasetError
from ddg.geometry import invert
from ddg.gm._demonstration import GRASP_TYPES
from ddg.hands import load_hand
from ddg.sensing import EM_SIZE, View
from ddg.sim import TrialRecording

__all__ = ["DatasetWriter", "N_WAYPOINTS"]

N_WAYPOINTS = 10
"""Waypoints per stored trajectory (the paper's 10 × 27 numbers)."""


def _library_objects() -> list[dict]:
    from ddg.objects import library_specs

    return [
        {
            "object_id": s.object_id,
            "class": s.cls,
            "split": s.split,
            "source": "library",
            "mesh_path": None,
            "seed": s.seed,
        }
        for s in library_specs()
    ]


def _write_parquet(table: pa.Table, final: Path) -> None:
    tmp = lay.tmp_name(final)
    pq.write_table(table, tmp, row_group_size=131072, compression="zstd")
    lay.commit_file(tmp, final)


class DatasetWriter:
    """Creates a store or appends to one; each :meth:`write_scene` is one atomic shard.

    Commit order of a shard: its arrays (``arrays/<shard>.zarr``), then the grasps Parquet
    and last the scenes Parquet, each written under a temporary name and renamed; the scenes
    rename is the commit. A scene is therefore fully in the store or absent, whatever moment
    a crash (even ``kill -9``) hits, and re-running the same work skips committed scenes
    (:meth:`has_scene`). Grasp ids are ``scene_index << 20 | k``: unique across shards,
    processes and resumes without coordination.

    Args:
        root: the store directory (created when absent).
        hand: hand name for a new store (its joint names go to info.json).
        generation: free-form generation parameters recorded in info.json.
        objects: object rows for ``meta/objects.parquet`` (default: the 294-object library,
            by reference).
        orphan_age_s: leftovers of interrupted writes older than this (s) are deleted on
            open; keep it above one shard's write time when several writers share a store.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        *,
        hand: str = "dlr2",
        generation: Mapping | None = None,
        objects: Sequence[Mapping] | None = None,
        orphan_age_s: float = 60.0,
    ) -> None:
        self.layout = lay.Layout(Path(root))
        self.root = self.layout.root
        if (self.root / "meta" / "info.json").is_file():
            self.info = lay.read_info(self.root)
            if not os.access(self.root / "meta", os.W_OK) or not os.access(
                self.layout.scenes_dir, os.W_OK
            ):
                raise DatasetError(f"store {self.root} is read-only (no write permission)")
        else:
            self.info = self._create(hand, generation, objects)
        self._hand_dim = int(self.info["hand"]["waypoint_dim"])
        self._query = IndexQuery(self.layout)
        self._known: dict[str, int] | None = None
        self._indices: dict[int, str] = {}
        self.cleanup(orphan_age_s)

    def _create(self, hand: str, generation, objects) -> dict:
        if self.root.exists() and any(self.root.iterdir()):
            raise DatasetError(f"{self.root} exists, is not empty and has no meta/info.json")
        try:
            self.layout.make_dirs()
        except OSError as exc:
            raise DatasetError(f"cannot create store {self.root}: {exc}") from exc
        h = load_hand(hand)
        rows = _library_objects() if objects is None else [dict(o) for o in objects]
        splits: dict[str, list[str]] = {}
        for r in rows:
            splits.setdefault(str(r.get("split")), []).append(str(r["object_id"]))
        table = pa.Table.from_pylist(
            [{k: r.get(k) for k in OBJECTS_SCHEMA.names} for r in rows], schema=OBJECTS_SCHEMA
        )
        _write_parquet(table, self.layout.meta / "objects.parquet")
        info = {
            "format": lay.FORMAT,
            "format_version": lay.FORMAT_VERSION,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "hand": {
                "name": hand,
                "joint_names": list(h.joint_names),
                "waypoint_dim": int(h.waypoint_dim),
            },
            "n_waypoints": N_WAYPOINTS,
            "grasp_types": list(GRASP_TYPES),
            "frames": {"traj_world": "world", "traj_cam": "OpenCV camera of the paired view"},
            "depth_encoding": "ddg_png_uint16: (224, 224) euclidean distance / 1.4 m * 65535",
            "generation": dict(generation or {}),
            "splits": splits,
            "counts": {"scenes": 0, "grasps": 0},
        }
        lay.write_info(self.root, info)
        return info

    # -- what is committed -------------------------------------------------------------------

    def _load_known(self) -> dict[str, int]:
        if self._known is None:
            table = self._query.sql(
                "scenes", lambda src: f"SELECT scene_id, scene_index FROM {src}"
            )
            known: dict[str, int] = {}
            if table is not None:
                ids, idx = table.column(0).to_pylist(), table.column(1).to_pylist()
                known = dict(zip(ids, idx, strict=True))
            self._known = known
            self._indices = {v: k for k, v in known.items()}
        return self._known

    @staticmethod
    def scene_shard(scene_id: str) -> str:
        """The shard name a single scene is written to (deterministic, so resumes reuse it)."""
        return "s-" + hashlib.sha1(scene_id.encode()).hexdigest()[:16]

    def has_scene(self, scene_id: str) -> bool:
        """Whether the scene is committed (by this or any earlier or concurrent writer)."""
        if self.layout.is_committed(self.scene_shard(scene_id)):
            return True
        return scene_id in self._load_known()

    def cleanup(self, max_age_s: float = 0.0) -> list[Path]:
        """Delete leftovers of interrupted writes and merges older than ``max_age_s`` s."""
        table = self._query.sql("scenes", lambda src: f"SELECT DISTINCT array_shard FROM {src}")
        referenced = set() if table is None else set(table.column(0).to_pylist())
        gone = self.layout.orphans(referenced, max_age_s)
        for p in gone:
            lay.remove(p)
        return gone

    # -- writing -----------------------------------------------------------------------------

    def write_scene(
        self,
        scene,
        views: Sequence[View],
        depth: Sequence[np.ndarray],
        grasps: Sequence[GraspRecord] | Mapping[str, Sequence],
        trajectories: np.ndarray,
        recordings: Sequence[TrialRecording | None] | None = None,
        *,
        gm: str = "GM1",
        em_images: np.ndarray | None = None,
        clouds: Sequence[np.ndarray] | None = None,
        scene_index: int | None = None,
    ) -> np.ndarray:
        """Commit one scene with its views and grasps atomically; returns the (G,) grasp ids.

        Args:
            scene: a ``ddg.scene.Scene`` (or its dict).
            views: the kept views (V); each grasp's ``view_id`` must be one of them.
            depth: V images: (224, 224) uint16 DDG-encoded, or the view's (H, W) float z-depth
                in metres (encoded here with ``ddg_depth_png``).
            grasps: G :class:`GraspRecord` (or a mapping of their fields to G-long columns).
            trajectories: (G, 10, 7 + D) float waypoints in the WORLD frame (m, wxyz, rad);
                the camera-frame copy is computed from each grasp's view.
            recordings: G trial recordings (None entries allowed) for replay.
            gm: the generative model that proposed the grasps ("GM1" / "GM2").
            em_images: optional (V, 224, 224, 3) EM images.
            clouds: optional V point clouds (P_i, 3), world frame, m.
            scene_index: the scene's integer index for grasp ids (default: from its id).
        """
        fields = scene_fields(scene)
        sid = fields["scene_id"]
        if self.has_scene(sid):
            raise DatasetError(f"scene {sid} is already in {self.root}; check has_scene first")
        index = default_scene_index(sid) if scene_index is None else int(scene_index)
        self._claim_index(index, sid)
        cols = grasp_columns(grasps)
        traj = np.asarray(trajectories, dtype=np.float64)
        n = len(cols["grasp_type"])
        if traj.shape != (n, N_WAYPOINTS, self._hand_dim) or not np.all(np.isfinite(traj)):
            raise DatasetError(
                f"trajectories of scene {sid} must be finite ({n}, {N_WAYPOINTS}, "
                f"{self._hand_dim}); got {traj.shape}"
            )
        if n >= 1 << GRASP_BITS:
            raise DatasetError(f"scene {sid} has {n} grasps; at most {(1 << GRASP_BITS) - 1}")
        views = list(views)
        by_id = {int(v.view_id): i for i, v in enumerate(views)}
        vcols = view_columns(views)
        missing = sorted(set(cols["view_id"]) - set(by_id))
        if missing:
            raise DatasetError(
                f"scene {sid}: grasps name views {missing} that are not given; "
                f"views: {sorted(by_id)}"
            )
        if len(depth) != len(views):
            raise DatasetError(f"scene {sid}: {len(views)} views but {len(depth)} depth images")
        arrays: dict[str, np.ndarray] = {}
        arrays["depth"] = np.stack(
            [depth_to_ddg(d, v) for d, v in zip(depth, views, strict=True)]
        ).reshape(len(views), EM_SIZE, EM_SIZE)
        T_cam_world = invert(np.stack([views[by_id[v]].T_world_cam for v in cols["view_id"]]))
        arrays["traj_world"] = traj.astype(np.float32)
        arrays["traj_cam"] = (to_frame(traj, T_cam_world) if n else traj).astype(np.float32)
        if em_images is not None:
            em = np.asarray(em_images)
            if em.shape != (len(views), EM_SIZE, EM_SIZE, 3):
                raise DatasetError(
                    f"scene {sid}: em_images must be ({len(views)}, 224, 224, 3); got {em.shape}"
                )
            arrays["em"] = em.astype(np.float16)
        if clouds is not None:
            if len(clouds) != len(views):
                raise DatasetError(f"scene {sid}: {len(views)} views but {len(clouds)} clouds")
            pts = [np.asarray(c, np.float32).reshape(-1, 3) for c in clouds]
            arrays["cloud_points"] = np.concatenate(pts) if pts else np.zeros((0, 3), np.float32)
            arrays["cloud_offsets"] = np.concatenate([[0], np.cumsum([len(p) for p in pts])])
        recs = [None] * n if recordings is None else list(recordings)
        if len(recs) != n:
            raise DatasetError(f"scene {sid}: {n} grasps but {len(recs)} recordings")
        rec_arrays, spans = pack_recordings(recs, self._hand_dim - 7)
        if spans[:, 1].any():
            arrays.update(rec_arrays)
        shard = self.scene_shard(sid)
        scene_row = {
            **fields,
            "scene_index": index,
            "gm": gm,
            "n_grasps": n,
            "n_views": len(views),
            **vcols,
            "array_shard": shard,
            "view_row": 0,
            "grasp_row": 0,
            "has_em": em_images is not None,
            "has_cloud": clouds is not None,
        }
        ids = (np.int64(index) << GRASP_BITS) | np.arange(n, dtype=np.int64)
        grasp_table = {
            **cols,
            "grasp_id": ids,
            "scene_id": [sid] * n,
            "object_id": [fields["object_id"]] * n,
            "split": [fields["split"]] * n,
            "class": [fields["class"]] * n,
            "gm": [gm] * n,
            "array_shard": [shard] * n,
            "array_row": np.arange(n, dtype=np.int32),
            "rec_frame_start": spans[:, 0],
            "rec_frames": spans[:, 1],
            "rec_contact_start": spans[:, 2],
            "rec_contacts": spans[:, 3],
        }
        self._commit(
            shard,
            pa.Table.from_pylist([scene_row], schema=SCENES_SCHEMA),
            _table(grasp_table, n, GRASPS_SCHEMA),
            arrays,
        )
        self._load_known()[sid] = index
        return ids

    def write_batch(
        self,
        scenes: Mapping[str, Sequence],
        grasps: Mapping[str, Sequence],
        arrays: Mapping[str, np.ndarray],
    ) -> np.ndarray:
        """Vectorised bulk path (importers, benchmarks): many scenes in one atomic shard.

        ``scenes`` maps scene columns (``SCENES_SCHEMA``; at least scene_id, scene_index,
        object_id, class, split, gm, n_grasps) to S-long columns; ``grasps`` maps grasp columns
        to G-long columns, G = Σ n_grasps, rows grouped by scene in ``scenes`` order;
        ``arrays`` holds at least ``traj_world`` and ``traj_cam`` (G, 10, 7 + D) float32.
        Ids, array rows and absent nullable columns are filled in. Returns the (G,) grasp ids.
        """
        sids = [str(s) for s in scenes["scene_id"]]
        done = [s for s in sids if self.has_scene(s)]
        if done or len(set(sids)) != len(sids):
            raise DatasetError(f"batch repeats scenes or holds committed ones: {done[:5]}")
        index = np.asarray(scenes["scene_index"], np.int64)
        for i, s in zip(index.tolist(), sids, strict=True):
            self._claim_index(i, s)
        counts = np.asarray(scenes["n_grasps"], np.int64)
        n = int(counts.sum())
        for name in ("traj_world", "traj_cam"):
            a = arrays.get(name)
            if a is None or a.shape != (n, N_WAYPOINTS, self._hand_dim) or a.dtype != np.float32:
                raise DatasetError(
                    f"batch {name} must be ({n}, {N_WAYPOINTS}, {self._hand_dim}) float32"
                )
        shard = "b-" + hashlib.sha1("\n".join(sids).encode()).hexdigest()[:16]
        scene_table, grasp_table = batch_tables(scenes, grasps, shard)
        self._commit(shard, scene_table, grasp_table, dict(arrays))
        known = self._load_known()
        known.update(zip(sids, index.tolist(), strict=True))
        return grasp_table.column("grasp_id").to_numpy()

    def _claim_index(self, index: int, scene_id: str) -> None:
        if not 0 <= index < 1 << (63 - GRASP_BITS):
            raise ConfigError(f"scene_index must be in [0, 2**43); got {index}")
        self._load_known()
        other = self._indices.get(index)
        if other is not None and other != scene_id:
            raise DatasetError(f"scene_index {index} of {scene_id} is taken by scene {other}")
        self._indices[index] = scene_id

    def _commit(self, shard: str, scenes: pa.Table, grasps: pa.Table, arrays: dict) -> None:
        group = self.layout.array_group(shard)
        lay.remove(group)  # the partial arrays of an interrupted earlier attempt
        write_shard_arrays(group, arrays)
        _write_parquet(grasps, self.layout.grasps_file(shard))
        _write_parquet(scenes, self.layout.scenes_file(shard))

    def close(self) -> dict:
        """Record the committed counts in info.json; returns them."""
        table = self._query.sql(
            "scenes", lambda src: f"SELECT count(*), coalesce(sum(n_grasps), 0) FROM {src}"
        )
        scenes, grasps = (
            (0, 0)
            if table is None
            else (int(table.column(0)[0].as_py()), int(table.column(1)[0].as_py()))
        )
        info = {**lay.read_info(self.root), "counts": {"scenes": scenes, "grasps": grasps}}
        lay.write_info(self.root, info)
        self.info = info
        self._query.close()
        return info["counts"]

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def batch_tables(
    scenes: Mapping[str, Sequence], grasps: Mapping[str, Sequence], shard: str
) -> tuple[pa.Table, pa.Table]:
    """The scenes and grasps index tables of a :meth:`DatasetWriter.write_batch` batch whose
    arrays are (or would be) the array shard ``shard``: grasp ids from each scene's
    ``scene_index`` and the grasp's place in its scene, array rows in batch order, absent
    nullable columns filled. No check, no I/O."""
    index = np.asarray(scenes["scene_index"], np.int64)
    counts = np.asarray(scenes["n_grasps"], np.int64)
    n, n_scenes = int(counts.sum()), len(index)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    k = np.arange(n, dtype=np.int64) - np.repeat(starts, counts)
    g = {
        **grasps,
        "grasp_id": (np.repeat(index, counts) << GRASP_BITS) | k,
        "array_shard": [shard] * n,
        "array_row": np.arange(n, dtype=np.int32),
    }
    for c in ("rec_frame_start", "rec_frames", "rec_contact_start", "rec_contacts"):
        g.setdefault(c, np.zeros(n, np.int64))
    s = {**scenes, "array_shard": [shard] * n_scenes, "grasp_row": starts}
    s.setdefault("view_row", np.zeros(n_scenes, np.int32))
    return _table(s, n_scenes, SCENES_SCHEMA), _table(g, n, GRASPS_SCHEMA)


def _table(columns: Mapping[str, Sequence], n: int, schema: pa.Schema) -> pa.Table:
    arrays = []
    for field in schema:
        v = columns.get(field.name)
        arrays.append(pa.nulls(n, field.type) if v is None else pa.array(v, type=field.type))
    return pa.Table.from_arrays(arrays, schema=schema)
