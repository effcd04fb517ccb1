"""Pinhole camera model of the Carmine 1.09, camera poses and the paper's view sampling.

Camera frame is OpenCV (x right, y down, z forward); ``T_world_cam`` maps camera coordinates to
world coordinates (world z up, table top at z = 0). Pixel ``(row v, col u)`` has its centre at
image coordinates ``(u, v)``, so the ray of pixel (v, u) is ``((u - cx)/fx, (v - cy)/fy, 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ddg.errors import SensingError
from ddg.geometry import as_generator

__all__ = [
    "CARMINE_1_09",
    "Intrinsics",
    "View",
    "look_at",
    "sample_views",
]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics and valid depth range of a depth camera.

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        fx, fy: focal lengths in pixels.
        cx, cy: principal point in pixels (pixel centres sit at integer coordinates).
        near, far: valid z-depth range in metres; depths outside it read as 0 (invalid).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float
    far: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise SensingError(
                f"image size must be positive; got {self.width}x{self.height} pixels"
            )
        if not (self.fx > 0 and self.fy > 0):
            raise SensingError(f"focal lengths must be > 0 pixels; got fx={self.fx}, fy={self.fy}")
        if not (0 < self.near < self.far):
            raise SensingError(
                f"depth range must satisfy 0 < near < far metres; got {self.near}, {self.far}"
            )

    @classmethod
    def from_fov(
        cls, width: int, height: int, fov_x: float, fov_y: float, near: float, far: float
    ) -> Intrinsics:
        """Intrinsics from full horizontal/vertical fields of view in radians."""
        fx = (width / 2.0) / math.tan(fov_x / 2.0)
        fy = (height / 2.0) / math.tan(fov_y / 2.0)
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0, near, far)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of an image of this camera."""
        return (self.height, self.width)

    def ray_directions(self) -> np.ndarray:
        """(H, W, 3) float64 camera-frame ray directions with z = 1 (so hit distance = z-depth)."""
        return _rays(self).copy()

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points in metres → (N, 2) image coordinates (u, v) in pixels."""
        p_cam = np.asarray(p_cam, dtype=np.float64)
        if p_cam.ndim != 2 or p_cam.shape[1] != 3:
            raise SensingError(f"points must have shape (N, 3); got {p_cam.shape}")
        z = p_cam[:, 2]
        return np.stack(
            [self.fx * p_cam[:, 0] / z + self.cx, self.fy * p_cam[:, 1] / z + self.cy], axis=1
        )


@lru_cache(maxsize=8)
def _rays(intr: Intrinsics) -> np.ndarray:
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    d = np.empty((intr.height, intr.width, 3))
    d[..., 0] = u[None, :]
    d[..., 1] = v[:, None]
    d[..., 2] = 1.0
    d.setflags(write=False)
    return d


#: Carmine 1.09 (PrimeSense short range): 640×480, 57.5° × 45° field of view, 0.35–1.4 m.
CARMINE_1_09 = Intrinsics.from_fov(640, 480, math.radians(57.5), math.radians(45.0), 0.35, 1.4)


@dataclass(frozen=True, eq=False)
class View:
    """One camera placement.

    Attributes:
        T_world_cam: (4, 4) float64 rigid transform, camera (OpenCV) → world, metres.
        intrinsics: the camera's pinhole model.
        view_id: index of the view within its scene (0 = the seed view the GM sees).
    """

    T_world_cam: np.ndarray
    intrinsics: Intrinsics = field(default=CARMINE_1_09)
    view_id: int = 0

    def __post_init__(self) -> None:
        T = np.asarray(self.T_world_cam, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise SensingError(f"T_world_cam must be a finite (4, 4) matrix; got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise SensingError("T_world_cam's rotation block is not a proper rotation matrix")
        T = T.copy()
        T.setflags(write=False)
        object.__setattr__(self, "T_world_cam", T)

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, metres."""
        return self.T_world_cam[:3, 3].copy()

    @property
    def gaze(self) -> np.ndarray:
        """(3,) unit optical axis (camera +z) in world coordinates."""
        return self.T_world_cam[:3, 2].copy()


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) ``T_world_cam`` of an OpenCV camera at ``eye`` looking at ``target`` (metres).

    Image "up" (−y) is as close to ``up`` as possible. When the gaze is parallel to ``up``
    (looking straight down or up) the world x axis, then y axis, is used as "up" instead.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64)
    for name, a in (("eye", eye), ("target", target), ("up", up)):
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise SensingError(f"{name} must be a finite (3,) vector; got {a!r}")
    z = target - eye
    dist = np.linalg.norm(z)
    if dist < 1e-9:
        raise SensingError(f"eye and target coincide at {eye.tolist()}; cannot aim the camera")
    z = z / dist
    for candidate in (up, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        x = np.cross(z, candidate)
        if np.linalg.norm(x) > 1e-6:
            break
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def _check_range(name: str, r, lo: float, hi: float) -> tuple[float, float]:
    a, b = (float(v) for v in r)
    if not (lo <= a <= b <= hi):
        raise SensingError(f"{name} range must satisfy {lo} <= low <= high <= {hi}; got {r}")
    return a, b


def sample_views(
    rng: np.random.Generator | int | None,
    target,
    n: int,
    elevation: tuple[float, float] = (math.radians(30.0), math.radians(57.0)),
    azimuth: tuple[float, float] = (0.0, 2.0 * math.pi),
    distance: tuple[float, float] = (0.4, 0.75),
    aim_noise: float = 0.01,
    intrinsics: Intrinsics = CARMINE_1_09,
    first_view_id: int = 0,
) -> list[View]:
    """Sample ``n`` camera views around ``target`` as in the paper's data collection, step 2.

    Elevation (radians above the table plane, paper: 30–57°), azimuth (radians about world z,
    paper: U[0, 2π]) and camera–target distance (metres) are each uniform in their range. The
    camera aims at ``target`` plus an isotropic Gaussian offset of ``aim_noise`` metres (σ) so
    the object is not always at the exact image centre.

    Args:
        rng: Generator or seed.
        target: (3,) world point to look at, metres (e.g. the object's centre).
        n: number of views (≥ 1).

    Returns:
        ``n`` views with ids ``first_view_id, first_view_id + 1, ...``.
    """
    rng = as_generator(rng)
    target = np.asarray(target, dtype=np.float64)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise SensingError(f"target must be a finite (3,) point; got {target!r}")
    if int(n) < 1:
        raise SensingError(f"number of views must be >= 1; got {n}")
    el = _check_range("elevation", elevation, -math.pi / 2, math.pi / 2)
    az = _check_range("azimuth", azimuth, -4 * math.pi, 4 * math.pi)
    dist = _check_range("distance", distance, 1e-3, 100.0)
    if aim_noise < 0:
        raise SensingError(f"aim_noise must be >= 0 metres; got {aim_noise}")
    n = int(n)
    e = rng.uniform(el[0], el[1], n)
    a = rng.uniform(az[0], az[1], n)
    d = rng.uniform(dist[0], dist[1], n)
    aim = target + rng.normal(0.0, aim_noise, (n, 3))
    offs = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=1)
    eyes = target + d[:, None] * offs
    return [
        View(look_at(eyes[i], aim[i]), intrinsics, first_view_id + i)
        for i in range(n)  # n views, not a per-pixel loop
    ]
