"""Import the original DDG layout into a native store and export a store to it.

``allData/<set>/<objectId>/<sceneId>/`` (see ``_ddg_files``). Mapping:

* set ↔ split (``train``/``training``/``Tr`` → train, ``val``/``validation``/``V`` → val,
  ``test``/``Te`` → test; other names are kept as the split).
* success 1 / 0 / −1 ↔ outcome success / failure / collided (cause ``collided_table``; a
  failure's cause is not in the format and imports as null).
* grasps are written in (gm_rank, grasp_id) order and imported with gm_rank = file order.
* waypoints: view frame ↔ world with ``to_ddg_view`` / ``from_ddg_view`` (the reflected
  frame and its quaternion convention are documented there); gazeDir / camPos are the paired
  view's optical axis and centre. An imported view's camera is rebuilt as x = right,
  y = −up, z = gaze with the Carmine 1.09 intrinsics; views are grouped by viewId and take
  the image of their first grasp.
* depth: the stored (224, 224) uint16 DDG encoding is the PNG, both ways, bit for bit.

Not in the format (so lost on export): scene pose / scale / mass / friction, failure causes,
``pushed``, EM scores, recordings, clouds, EM images, the generative model's name.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddg.data._dataset import Dataset, views_of
from ddg.data._ddg_files import GRASP_DTYPE, ROW_FLOATS, DdgScene, read_ddg_scene, write_ddg_scene
from ddg.data._frames import ddg_view_matrix, from_ddg_view, to_ddg_view
from ddg.data._records import GraspRecord
from ddg.data._writer import N_WAYPOINTS, DatasetWriter
from ddg.errors import ConfigError, DatasetError
from ddg.gm._demonstration import GRASP_TYPES
from ddg.objects import CLASSES
from ddg.sensing import CARMINE_1_09, View
from ddg.sim import Cause

__all__ = ["ConversionReport", "export_ddg", "import_ddg"]

_SETS = {
    "train": "train",
    "training": "train",
    "tr": "train",
    "val": "val",
    "validation": "val",
    "validate": "val",
    "v": "val",
    "test": "test",
    "testing": "test",
    "te": "test",
}
_SUCCESS = {"success": 1.0, "failure": 0.0, "collided": -1.0}
_OUTCOME = {1.0: "success", 0.0: "failure", -1.0: "collided"}


@dataclass
class ConversionReport:
    """What an import or export did: counts, and the scene folders it skipped and why."""

    scenes: int = 0
    grasps: int = 0
    skipped: list[tuple[str, str]] = field(default_factory=list)
    layouts: dict[str, int] = field(default_factory=dict)
    """graspData.data record layout → scene folders read with it."""
    notes: list[tuple[str, str]] = field(default_factory=list)
    """(scene folder, what was tolerated): read, but not as the format says."""

    def to_dict(self) -> dict:
        return {
            "scenes": self.scenes,
            "grasps": self.grasps,
            "skipped": [{"scene": s, "reason": r} for s, r in self.skipped],
            "layouts": dict(self.layouts),
            "notes": [{"scene": s, "note": n} for s, n in self.notes],
        }


def _class_of(object_id: str) -> str | None:
    low = object_id.lower()
    hits = [c for c in CLASSES if low.startswith(c)]
    return max(hits, key=len) if hits else None


def _camera(gaze: np.ndarray, cam_pos: np.ndarray) -> np.ndarray:
    V = ddg_view_matrix(gaze)[0]
    T = np.eye(4)
    T[:3, :3] = np.stack([V[0], -V[1], V[2]], axis=1)
    T[:3, 3] = cam_pos
    return T


def _convert(folder: Path, split: str, object_id: str, gm: str, wp_dim: int, notes: list):
    """One scene folder → store rows. Refuses only what makes the folder unreadable (sizes,
    outcome codes, a grasp with no valid type); anything else is read and noted."""
    s = read_ddg_scene(folder)
    n = len(s.data)
    if ROW_FLOATS - 15 != N_WAYPOINTS * wp_dim:
        raise DatasetError(
            f"DDG rows hold {ROW_FLOATS - 15} waypoint numbers; the store's hand "
            f"needs {N_WAYPOINTS} × {wp_dim}"
        )
    codes = s.data[:, 0]
    bad = [float(c) for c in codes if float(c) not in _OUTCOME]
    if bad:
        raise DatasetError(f"DDG scene {folder}: success values {bad[:3]} are not 1, 0 or -1")
    types = s.grasps["grasp_type"].astype(int)
    onehot = s.data[:, 5:15]
    set_rows = onehot.max(axis=1) > 0
    from_hot = np.argmax(onehot, axis=1)
    out_of_range = (types < 0) | (types >= len(GRASP_TYPES))
    if np.any(out_of_range & ~set_rows):
        raise DatasetError(
            f"DDG scene {folder}: graspType outside 0..{len(GRASP_TYPES) - 1} and no one-hot"
        )
    if out_of_range.any():
        notes.append((str(folder), f"{int(out_of_range.sum())} graspType values outside "
                      f"0..{len(GRASP_TYPES) - 1}; took the one-hot's type"))  # fmt: skip
        types = np.where(out_of_range, from_hot, types)
    disagree = set_rows & (from_hot != types)
    if disagree.any():
        notes.append((str(folder), f"{int(disagree.sum())} grasp-type one-hots disagree with "
                      "graspType; kept graspType"))  # fmt: skip
    if np.any(s.grasps["waypoint_count"] != N_WAYPOINTS):
        notes.append((str(folder), f"waypointCount is not {N_WAYPOINTS}; read the "
                      f"{N_WAYPOINTS} waypoints data.bin holds"))  # fmt: skip
    if s.missing_images:
        notes.append((str(folder), f"{len(s.missing_images)} images missing (first: "
                      f"images/{s.missing_images[0]}.png); their depth reads as invalid"))  # fmt: skip
    gaze, cam = s.grasps["gaze"].astype(np.float64), s.grasps["cam_pos"].astype(np.float64)
    traj = from_ddg_view(s.data[:, 15:].reshape(n, N_WAYPOINTS, wp_dim), gaze, cam)
    views, depth, seen = [], [], {}
    for k, vid in enumerate(s.grasps["view_id"].astype(int).tolist()):
        if vid not in seen:
            seen[vid] = k
            views.append(View(_camera(gaze[k], cam[k]), CARMINE_1_09, vid))
            depth.append(s.images[k])
    outcomes = [_OUTCOME[float(c)] for c in codes]
    grasps = [
        GraspRecord(
            grasp_type=int(types[k]),
            view_id=int(s.grasps["view_id"][k]),
            likelihood=float(s.grasps["likelihood"][k]),
            gm_rank=k,
            outcome=outcomes[k],
            cause=Cause.COLLIDED_TABLE if outcomes[k] == "collided" else None,
            lift_drift=tuple(float(v) for v in s.data[k, 1:5]),
        )
        for k in range(n)
    ]
    name = folder.name
    scene_id = name if name.startswith(f"{object_id}-") else f"{object_id}-{name}"
    seed = name.rsplit("-", 1)[-1]
    scene = {
        "scene_id": scene_id,
        "object_id": object_id,
        "cls": _class_of(object_id),
        "split": split,
        "seed": int(seed) if seed.isdigit() and len(seed) < 19 else None,
    }
    return scene, views, depth, grasps, traj, s.record_layout


def _root_of(src: Path) -> Path:
    root = src / "allData" if (src / "allData").is_dir() else src
    if not root.is_dir():
        raise DatasetError(f"DDG data {src} does not exist (expected allData/<set>/...)")
    return root


def import_ddg(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    skip_bad: bool = False,
    gm: str = "GM1",
    hand: str = "dlr2",
) -> ConversionReport:
    """Import ``src`` (an ``allData`` folder or its parent) into the store ``dst``.

    Resumable: scenes already in ``dst`` are skipped. A malformed scene folder raises one
    DatasetError naming it, unless ``skip_bad``: then it is listed in the report's ``skipped``
    and the rest is imported.
    """
    root = _root_of(Path(src))
    report = ConversionReport()
    writer = DatasetWriter(dst, hand=hand, generation={"imported_from": str(root), "gm": gm})
    wp_dim = int(writer.info["hand"]["waypoint_dim"])
    try:
        for set_dir in sorted(p for p in root.iterdir() if p.is_dir()):
            split = _SETS.get(set_dir.name.lower(), set_dir.name)
            for obj_dir in sorted(p for p in set_dir.iterdir() if p.is_dir()):
                for folder in sorted(p for p in obj_dir.iterdir() if p.is_dir()):
                    try:
                        notes: list[tuple[str, str]] = []
                        scene, views, depth, grasps, traj, layout = _convert(
                            folder, split, obj_dir.name, gm, wp_dim, notes
                        )
                    except (DatasetError, ConfigError) as exc:
                        if not skip_bad:
                            raise
                        report.skipped.append((str(folder), str(exc)))
                        continue
                    if writer.has_scene(scene["scene_id"]):
                        continue
                    writer.write_scene(scene, views, depth, grasps, traj, gm=gm)
                    report.notes.extend(notes)
                    report.layouts[layout] = report.layouts.get(layout, 0) + 1
                    report.scenes += 1
                    report.grasps += len(grasps)
    finally:
        writer.close()
    return report


def export_ddg(src_store: str | os.PathLike, dst: str | os.PathLike) -> ConversionReport:
    """Write every scene of a native store as ``dst/allData/<split>/<object>/<scene>/``.

    Scene folders that already exist are skipped (listed in the report), so an interrupted
    export can be re-run.
    """
    report = ConversionReport()
    out = Path(dst) / "allData"
    with Dataset.open(src_store) as ds:
        scenes = ds.scenes(columns=["scene_id", "object_id", "split"], order_by="scene_index")
        for row in scenes.to_pylist():
            folder = out / (row["split"] or "unknown") / row["object_id"] / row["scene_id"]
            if folder.exists():
                report.skipped.append((str(folder), "exists"))
                continue
            n = _export_scene(ds, row["scene_id"], folder)
            report.scenes += 1
            report.grasps += n
    return report


def _export_scene(ds: Dataset, scene_id: str, folder: Path) -> int:
    arrays = ds.scene_arrays(scene_id)
    views = {v.view_id: (i, v) for i, v in enumerate(views_of(arrays["row"]))}
    where = f"scene_id = '{scene_id.replace(chr(39), chr(39) * 2)}'"
    g = ds.grasps(where, order_by="gm_rank, grasp_id").to_pylist()
    pos = {int(i): k for k, i in enumerate(arrays["grasp_ids"])}
    n = len(g)
    data = np.zeros((n, ROW_FLOATS), np.float32)
    meta = np.zeros(n, GRASP_DTYPE)
    images = np.zeros((n, 224, 224), np.uint16)
    traj = np.stack([arrays["traj_world"][pos[r["grasp_id"]]] for r in g]) if n else None
    for k, r in enumerate(g):
        i, view = views[r["view_id"]]
        data[k, 0] = _SUCCESS[r["outcome"]]
        data[k, 1:5] = [
            np.nan if r[c] is None else r[c]
            for c in ("drift_t_lift", "drift_r_lift", "drift_t_hold", "drift_r_hold")
        ]
        data[k, 5 + r["grasp_type"]] = 1.0
        meta[k] = (
            r["view_id"],
            N_WAYPOINTS,
            r["likelihood"],
            r["grasp_type"],
            view.gaze,
            view.position,
        )
        images[k] = arrays["depth"][i]
    if n:
        data[:, 15:] = to_ddg_view(traj, meta["gaze"], meta["cam_pos"]).reshape(n, -1)
    write_ddg_scene(folder, DdgScene(data, meta, images))
    return n
