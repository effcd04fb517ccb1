"""Bytes of one scene folder of the original DDG layout (DESIGN.md §6), little-endian.

``data.bin``: N × 285 float32 — [0] success (1, 0, −1 = a kept colliding grasp), [1..4] lift
drift, [5..14] grasp-type one-hot, [15..284] 10 × 27 waypoints in the view frame.
``graspData.data``: int32 N, then N records of (int32 viewId, int32 waypointCount, float32
likelihood, int32 graspType, float32 gazeDir[3], float32 camPos[3]) = 40 bytes each. The original
simulator's history also wrote records without the likelihood (36 bytes each); the reader infers
the record size from the file length and the count (:data:`RECORD_LAYOUTS`), and the writer
writes the 40-byte layout.
``images/<k>.png``: the 224 × 224 16-bit depth image paired with grasp k (0-based).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddg.data import _layout as lay
from ddg.errors import DatasetError, SensingError
from ddg.sensing import EM_SIZE, read_ddg_png, write_ddg_png

__all__ = [
    "GRASP_DTYPE",
    "RECORD_LAYOUTS",
    "ROW_FLOATS",
    "DdgScene",
    "read_ddg_scene",
    "write_ddg_scene",
]

ROW_FLOATS = 285
GRASP_DTYPE = np.dtype(
    [
        ("view_id", "<i4"),
        ("waypoint_count", "<i4"),
        ("likelihood", "<f4"),
        ("grasp_type", "<i4"),
        ("gaze", "<f4", (3,)),
        ("cam_pos", "<f4", (3,)),
    ]
)
_GRASP_DTYPE_36 = np.dtype([d for d in GRASP_DTYPE.descr if d[0] != "likelihood"])
RECORD_LAYOUTS: dict[int, str] = {
    GRASP_DTYPE.itemsize: "40-byte records (with likelihood)",
    _GRASP_DTYPE_36.itemsize: "36-byte records (without likelihood)",
}
"""graspData.data record size (bytes) → its name; a 36-byte file imports likelihood NaN."""


@dataclass(frozen=True, eq=False)
class DdgScene:
    """One scene folder: ``data`` (N, 285) float32, ``grasps`` (N,) GRASP_DTYPE records,
    ``images`` (N, 224, 224) uint16."""

    data: np.ndarray
    grasps: np.ndarray
    images: np.ndarray
    record_layout: str = RECORD_LAYOUTS[40]
    """Which graspData.data layout the folder used (a value of :data:`RECORD_LAYOUTS`)."""
    missing_images: tuple[int, ...] = ()
    """Grasps whose images/<k>.png is absent (their image reads as all-invalid zeros)."""


def read_ddg_scene(folder: Path) -> DdgScene:
    """Read and check one scene folder; any inconsistency is a DatasetError naming it."""
    data_path, meta_path = folder / "data.bin", folder / "graspData.data"
    for p in (data_path, meta_path):
        if not p.is_file():
            raise DatasetError(f"DDG scene {folder}: {p.name} is missing")
    raw = data_path.read_bytes()
    if len(raw) % (ROW_FLOATS * 4):
        raise DatasetError(
            f"DDG scene {folder}: data.bin has {len(raw)} bytes, not a multiple of "
            f"{ROW_FLOATS} × 4 = {ROW_FLOATS * 4} (one grasp row)"
        )
    data = np.frombuffer(raw, "<f4").reshape(-1, ROW_FLOATS).astype(np.float32)
    meta = meta_path.read_bytes()
    if len(meta) < 4:
        raise DatasetError(f"DDG scene {folder}: graspData.data has no int32 count")
    count = int(np.frombuffer(meta[:4], "<i4")[0])
    body = len(meta) - 4
    size = body // count if count > 0 and body % count == 0 else (40 if body == 0 else None)
    if count < 0 or size not in RECORD_LAYOUTS:
        raise DatasetError(
            f"DDG scene {folder}: graspData.data says {count} grasps but holds {body} bytes of "
            f"records; expected {count} × 40 = {max(count, 0) * 40} (with likelihood) or "
            f"{count} × 36 = {max(count, 0) * 36} (without)"
        )
    if count != len(data):
        raise DatasetError(
            f"DDG scene {folder}: data.bin holds {len(data)} grasps but graspData.data "
            f"counts {count}"
        )
    if size == GRASP_DTYPE.itemsize:
        grasps = np.frombuffer(meta[4:], GRASP_DTYPE).copy()
    else:
        short = np.frombuffer(meta[4:], _GRASP_DTYPE_36)
        grasps = np.zeros(count, GRASP_DTYPE)
        for name in short.dtype.names:
            grasps[name] = short[name]
        grasps["likelihood"] = np.nan
    images = np.zeros((count, EM_SIZE, EM_SIZE), np.uint16)
    missing = []
    for k in range(count):
        png = folder / "images" / f"{k}.png"
        if not png.is_file():
            missing.append(k)
            continue
        try:
            img = read_ddg_png(png)
        except SensingError as exc:
            raise DatasetError(f"DDG scene {folder}: {exc}") from exc
        if img.shape != (EM_SIZE, EM_SIZE):
            raise DatasetError(
                f"DDG scene {folder}: images/{k}.png is {img.shape}, "
                f"expected ({EM_SIZE}, {EM_SIZE})"
            )
        images[k] = img
    return DdgScene(data, grasps, images, RECORD_LAYOUTS[size], tuple(missing))


def write_ddg_scene(folder: Path, scene: DdgScene) -> None:
    """Write one scene folder atomically (a temporary sibling folder renamed into place)."""
    n = len(scene.data)
    if scene.data.shape != (n, ROW_FLOATS) or len(scene.grasps) != n or len(scene.images) != n:
        raise DatasetError(
            f"DDG scene {folder}: data {scene.data.shape}, "
            f"{len(scene.grasps)} records and {len(scene.images)} images disagree"
        )
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = lay.tmp_name(folder)
    (tmp / "images").mkdir(parents=True)
    (tmp / "data.bin").write_bytes(np.ascontiguousarray(scene.data, "<f4").tobytes())
    meta = np.asarray([n], "<i4").tobytes() + np.asarray(scene.grasps, GRASP_DTYPE).tobytes()
    (tmp / "graspData.data").write_bytes(meta)
    for k, img in enumerate(scene.images):
        write_ddg_png(tmp / "images" / f"{k}.png", np.asarray(img, np.uint16))
    os.replace(tmp, folder)
