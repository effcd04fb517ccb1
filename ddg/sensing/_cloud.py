"""Point clouds from depth images: back-projection, object segmentation, calibration noise."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ddg.errors import SensingError
from ddg.geometry import as_generator, transform_points
from ddg.sensing._camera import Intrinsics, View, _rays
from ddg.sensing._depth import OBJECT_LABEL, DepthFrame

__all__ = [
    "MIN_OBJECT_POINTS",
    "Cloud",
    "check_depth",
    "depth_to_points",
    "frame_to_cloud",
    "has_enough_points",
    "require_enough_points",
    "voxel_downsample",
]

#: The paper (data collection, step 6) discards views with fewer object depth points than this.
MIN_OBJECT_POINTS = 250


def check_depth(depth, intrinsics: Intrinsics) -> np.ndarray:
    """Validate a depth image: (H, W) of the camera's shape, finite, ≥ 0; returns float32."""
    depth = np.asarray(depth)
    if depth.shape != intrinsics.shape:
        raise SensingError(
            f"depth must have shape {intrinsics.shape} (H, W) for this camera; got {depth.shape}"
        )
    if not np.issubdtype(depth.dtype, np.floating):
        raise SensingError(f"depth must be floating-point metres; got dtype {depth.dtype}")
    if not np.all(np.isfinite(depth)):
        raise SensingError(
            f"depth has {int(np.sum(~np.isfinite(depth)))} non-finite pixels; use 0 for invalid"
        )
    if np.any(depth < 0):
        raise SensingError("depth has negative pixels; expected metres >= 0 (0 = invalid)")
    return depth.astype(np.float32, copy=False)


def depth_to_points(depth, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project the valid (> 0) pixels of a z-depth image.

    Args:
        depth: (H, W) float z-depth in metres, 0 = invalid.
        intrinsics: the camera that took it.

    Returns:
        ``(p_cam, pixels)``: (N, 3) float32 camera-frame points (metres) and (N, 2) int32
        pixel indices ``(row, col)``, in row-major pixel order.
    """
    depth = check_depth(depth, intrinsics)
    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    p_cam = (_rays(intrinsics)[rows, cols] * z[:, None]).astype(np.float32)
    return p_cam, np.stack([rows, cols], axis=1).astype(np.int32)


@dataclass(frozen=True, eq=False)
class Cloud:
    """A segmented point cloud of one view.

    Attributes:
        points: (N, 3) float32 world-frame points, metres, calibration noise included.
        pixels: (N, 2) int32 ``(row, col)`` of each point's pixel in the depth image.
        labels: (N,) int16 raycast label of each point.
        view: the camera placement the cloud was seen from.
        calib_offset: (N, 3) or (1, 3) float64 world-frame offset that was added, metres.
    """

    points: np.ndarray
    pixels: np.ndarray
    labels: np.ndarray
    view: View
    calib_offset: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @property
    def viewpoint(self) -> np.ndarray:
        """(3,) world position of the camera, metres (orient normals towards it)."""
        return self.view.position


def frame_to_cloud(
    frame: DepthFrame,
    rng: np.random.Generator | int | None,
    calib_sigma: float = 0.004,
    labels: Sequence[int] = (OBJECT_LABEL,),
    calib_mode: Literal["shared", "per_point"] = "shared",
) -> Cloud:
    """World-frame cloud of the pixels of ``frame`` whose raycast label is in ``labels``.

    Segmentation is ground truth: a pixel belongs to the object when its ray hit the object's
    mesh (the simulator knows it; the paper's simulated clouds are of the object alone).

    Calibration noise (paper, data collection step 3): "All points in the point cloud P_s are
    shifted by a three-dimensional vector sampled from a Gaussian distribution with μ = 0 and
    σ = 0.004 m". "A three-dimensional vector" (singular) shifting "all points", and the stated
    purpose, to "simulate calibration errors" (a camera-to-world pose error, which moves the
    whole cloud rigidly), both read as **one offset per cloud**: ``calib_mode="shared"``, the
    default. The method section's "positional noise to each point" is also satisfied by adding
    that one vector to each point. ``calib_mode="per_point"`` draws an independent vector per
    point instead (the reading of an earlier brief). σ is per axis, in metres, world frame.

    Args:
        frame: a rendered depth frame.
        rng: Generator or seed for the calibration offset.
        calib_sigma: σ of the offset per axis, metres (paper: 0.004); 0 disables it.
        labels: raycast labels to keep (each must be one of ``frame.known_labels``).
        calib_mode: ``"shared"`` (one vector per cloud) or ``"per_point"``.

    Returns:
        A :class:`Cloud`; it may have fewer than :data:`MIN_OBJECT_POINTS` points (see
        :func:`has_enough_points`), or none.
    """
    if not isinstance(frame, DepthFrame):
        raise SensingError(f"frame_to_cloud needs a DepthFrame; got {type(frame).__name__}")
    labels = tuple(int(v) for v in labels)
    unknown = [v for v in labels if v not in frame.known_labels]
    if not labels or unknown:
        raise SensingError(
            f"unknown label(s) {unknown or list(labels)}; known labels of this frame: "
            f"{list(frame.known_labels)}"
        )
    if not (calib_sigma >= 0 and np.isfinite(calib_sigma)):
        raise SensingError(f"calib_sigma must be a finite value >= 0 metres; got {calib_sigma}")
    if calib_mode not in ("shared", "per_point"):
        raise SensingError(f"calib_mode must be 'shared' or 'per_point'; got {calib_mode!r}")
    intr = frame.view.intrinsics
    depth = np.where(np.isin(frame.labels, labels), frame.depth, 0.0).astype(np.float32)
    p_cam, pixels = depth_to_points(depth, intr)
    p_world = transform_points(frame.view.T_world_cam, p_cam.astype(np.float64))
    rng = as_generator(rng)
    n_off = 1 if calib_mode == "shared" else len(p_world)
    offset = rng.normal(0.0, calib_sigma, (n_off, 3)) if calib_sigma > 0 else np.zeros((1, 3))
    points = (p_world + offset).astype(np.float32)
    return Cloud(points, pixels, frame.labels[pixels[:, 0], pixels[:, 1]], frame.view, offset)


def has_enough_points(cloud: Cloud | np.ndarray, minimum: int = MIN_OBJECT_POINTS) -> bool:
    """True when the cloud keeps its view under the paper's rule (≥ ``minimum`` points)."""
    return len(cloud) >= minimum


def require_enough_points(cloud: Cloud | np.ndarray, minimum: int = MIN_OBJECT_POINTS) -> None:
    """Raise :class:`SensingError` when the cloud has fewer than ``minimum`` points."""
    if len(cloud) < minimum:
        raise SensingError(
            f"cloud has {len(cloud)} points; a view needs at least {minimum} object points "
            f"(the paper discards sparser views)"
        )


def voxel_downsample(points, voxel: float) -> np.ndarray:
    """Indices (M,) int64 of one point per occupied ``voxel``-metre cube (the first, in order).

    Deterministic; used to bound feature-estimation cost on very dense clouds.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise SensingError(f"points must have shape (N, 3); got {points.shape}")
    if not voxel > 0:
        raise SensingError(f"voxel size must be > 0 metres; got {voxel}")
    _, first = np.unique(_voxel_keys(points, voxel), return_index=True)
    return np.sort(first)


def _voxel_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """(N,) int64 id of each point's ``voxel``-metre cube (grid anchored at the minimum)."""
    keys = np.floor((points - points.min(axis=0)) / voxel).astype(np.int64)
    dims = keys.max(axis=0) + 1
    return (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
