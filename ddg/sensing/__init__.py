"""Sensing: a Carmine-1.09-like depth camera, view sampling, clouds, surface features, EM images.

Frames (DESIGN.md §2): world z up, table top at z = 0; camera frame OpenCV (x right, y down,
z forward); ``T_world_cam`` maps camera coordinates to world. Depth is z-depth in metres, 0 =
invalid.
"""

from ddg.sensing._camera import CARMINE_1_09, Intrinsics, View, look_at, sample_views
from ddg.sensing._cloud import (
    MIN_OBJECT_POINTS,
    Cloud,
    check_depth,
    depth_to_points,
    frame_to_cloud,
    has_enough_points,
    require_enough_points,
    voxel_downsample,
)
from ddg.sensing._depth import (
    NO_HIT,
    OBJECT_LABEL,
    TABLE_LABEL,
    DepthFrame,
    DepthNoise,
    DepthRenderer,
    table_mesh,
)
from ddg.sensing._em_image import (
    CROP_ROI,
    DDG_MAX_RANGE,
    EM_SIZE,
    crop_source_pixels,
    ddg_depth_from_png,
    ddg_depth_png,
    ddg_grid_intrinsics,
    em_image,
    em_image_from_ddg,
    image_curvatures,
    read_ddg_png,
    write_ddg_png,
)
from ddg.sensing._features import Features, estimate_features, voxel_centroids

__all__ = [
    "CARMINE_1_09",
    "CROP_ROI",
    "DDG_MAX_RANGE",
    "EM_SIZE",
    "MIN_OBJECT_POINTS",
    "NO_HIT",
    "OBJECT_LABEL",
    "TABLE_LABEL",
    "Cloud",
    "DepthFrame",
    "DepthNoise",
    "DepthRenderer",
    "Features",
    "Intrinsics",
    "View",
    "check_depth",
    "crop_source_pixels",
    "depth_to_points",
    "ddg_depth_from_png",
    "ddg_depth_png",
    "ddg_grid_intrinsics",
    "em_image",
    "em_image_from_ddg",
    "estimate_features",
    "frame_to_cloud",
    "has_enough_points",
    "image_curvatures",
    "look_at",
    "read_ddg_png",
    "require_enough_points",
    "sample_views",
    "table_mesh",
    "voxel_centroids",
    "voxel_downsample",
    "write_ddg_png",
]
