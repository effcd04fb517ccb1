"""Arrow schemas of the store's Parquet index: scenes, grasps and objects."""

from __future__ import annotations

import pyarrow as pa

__all__ = [
    "EM_SCORE_COLUMNS",
    "GRASPS_SCHEMA",
    "OBJECTS_SCHEMA",
    "SCENES_SCHEMA",
    "grasp_id",
    "GRASP_BITS",
]

GRASP_BITS = 20
"""grasp_id = scene_index << GRASP_BITS | index of the grasp in its scene (≤ 1,048,575)."""


def grasp_id(scene_index: int, k: int) -> int:
    """Global id of the ``k``-th grasp of the scene with index ``scene_index``."""
    return (int(scene_index) << GRASP_BITS) | int(k)


_f64 = pa.float64()
_f32 = pa.float32()

SCENES_SCHEMA = pa.schema(
    [
        ("scene_id", pa.string()),
        ("scene_index", pa.int64()),
        ("object_id", pa.string()),
        ("class", pa.string()),
        ("split", pa.string()),
        ("gm", pa.string()),
        ("position", pa.list_(_f64, 3)),  # object frame origin in the world, m
        ("quat_wxyz", pa.list_(_f64, 4)),
        ("scale", _f64),
        ("mass", _f64),  # kg
        ("friction", _f64),
        ("seed", pa.int64()),
        ("n_grasps", pa.int32()),
        ("n_views", pa.int32()),
        ("view_ids", pa.list_(pa.int32())),
        ("view_T_world_cam", pa.list_(pa.list_(_f64, 16))),  # row-major 4×4, OpenCV camera
        ("view_intrinsics", pa.list_(pa.list_(_f64, 8))),  # w, h, fx, fy, cx, cy, near, far
        ("array_shard", pa.string()),
        ("view_row", pa.int32()),  # first row of this scene's views in the shard's view arrays
        ("grasp_row", pa.int32()),  # first row of this scene's grasps in the shard's arrays
        ("has_em", pa.bool_()),
        ("has_cloud", pa.bool_()),
    ]
)

EM_SCORE_COLUMNS = ("em1", "em2", "em3", "emg")
"""Grasps index columns holding an EM's success probability, one per architecture (the
checkpoint's ``arch``); filled in after generation (``ddg eval-em --write-scores``), else null."""

GRASPS_SCHEMA = pa.schema(
    [
        ("grasp_id", pa.int64()),
        ("scene_id", pa.string()),
        ("object_id", pa.string()),
        ("split", pa.string()),
        ("class", pa.string()),
        ("gm", pa.string()),
        ("grasp_type", pa.int8()),
        ("grasp_type_name", pa.string()),
        ("view_id", pa.int32()),
        ("likelihood", _f32),
        ("gm_rank", pa.int32()),
        ("outcome", pa.string()),  # success | failure | collided
        ("cause", pa.string()),  # null for a success or when unknown
        ("pushed", pa.bool_()),
        ("drift_t_lift", _f32),  # m; null when the trial did not reach the lift
        ("drift_r_lift", _f32),  # rad
        ("drift_t_hold", _f32),  # m
        ("drift_r_hold", _f32),  # rad
        ("em1", _f32),  # EM success probabilities, filled in later
        ("em2", _f32),
        ("em3", _f32),
        ("emg", _f32),  # EM-G's (ddg.em._emg); stores written before it read it as null
        ("array_shard", pa.string()),
        ("array_row", pa.int32()),  # row of the grasp in the shard's trajectory arrays
        ("rec_frame_start", pa.int64()),
        ("rec_frames", pa.int32()),  # 0 = no recording
        ("rec_contact_start", pa.int64()),
        ("rec_contacts", pa.int32()),
    ]
)

OBJECTS_SCHEMA = pa.schema(
    [
        ("object_id", pa.string()),
        ("class", pa.string()),
        ("split", pa.string()),
        ("source", pa.string()),  # "library" (ddg.objects, regenerated) or "files"
        ("mesh_path", pa.string()),  # relative to the store root; null for library objects
        ("seed", pa.int64()),
    ]
)

GRASP_COLUMNS: tuple[str, ...] = tuple(GRASPS_SCHEMA.names)
SCENE_COLUMNS: tuple[str, ...] = tuple(SCENES_SCHEMA.names)
