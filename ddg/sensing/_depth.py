"""Depth images by raycasting triangle meshes (open3d), with a Carmine/Kinect-like noise model."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import open3d as o3d
import trimesh

from ddg.errors import SensingError
from ddg.geometry import as_generator
from ddg.sensing._camera import Intrinsics, View, _rays

__all__ = [
    "NO_HIT",
    "OBJECT_LABEL",
    "TABLE_LABEL",
    "DepthFrame",
    "DepthNoise",
    "DepthRenderer",
    "table_mesh",
]

#: Label of pixels whose ray hits nothing.
NO_HIT = -1
#: Conventional labels for the table and the object (any other int ≥ 0 may name fixtures).
TABLE_LABEL = 0
OBJECT_LABEL = 1


def table_mesh(size: float = 1.2, thickness: float = 0.04) -> trimesh.Trimesh:
    """A square table box, ``size`` × ``size`` × ``thickness`` metres, top face at z = 0."""
    if size <= 0 or thickness <= 0:
        raise SensingError(f"table size and thickness must be > 0 m; got {size}, {thickness}")
    box = trimesh.creation.box(extents=(size, size, thickness))
    box.apply_translation((0.0, 0.0, -thickness / 2.0))
    return box


@dataclass(frozen=True)
class DepthNoise:
    """Sensor noise model of a structured-light (Carmine 1.09 / Kinect v1) depth camera.

    Applied in this order to each pixel's exact z-depth ``z`` (metres):

    1. **Grazing dropout.** A pixel is invalid (0) when the angle between its ray and the hit
       surface normal exceeds ``max_incidence`` (radians): the projected speckle pattern is
       too stretched there for block matching. Nguyen et al. 2012 report the axial noise
       exploding beyond ≈ 70–80°; real Kinect/Carmine images lose such pixels.
    2. **Axial noise.** ``z += N(0, σ(z))`` with ``σ(z) = sigma0 + sigma2 · (z − z0)²``,
       the fit of C. V. Nguyen, S. Izadi, D. Lovell, "Modeling Kinect sensor noise for improved
       3D reconstruction and tracking", 3DIMPVT 2012 (σ = 0.0012 + 0.0019 (z − 0.4)² m, for
       incidence angles below ≈ 60°). The lateral noise of that paper (≈ 1 px) is not modelled.
    3. **Disparity quantisation.** Structured-light sensors measure disparity
       ``d = f·b / z`` in sub-pixel steps; z is rounded to the nearest step of
       ``subpixel`` pixels with baseline ``baseline`` (Kinect/Carmine: b ≈ 0.075 m, 1/8 px,
       the model Blensor's Kinect simulator and Khoshelham & Elberink 2012 use), giving
       depth steps of ≈ z² · subpixel / (f·b): ≈ 0.7 mm at 0.5 m, 2.9 mm at 1 m.
    4. **Range.** z outside ``[near, far]`` of the intrinsics reads 0.

    The projector–camera shadow of a real sensor (a thin invalid band beside occluding edges)
    is not modelled; the object segmentation comes from the raycast labels instead.
    """

    sigma0: float = 0.0012
    sigma2: float = 0.0019
    z0: float = 0.4
    baseline: float = 0.075
    subpixel: float = 1.0 / 8.0
    max_incidence: float = math.radians(78.0)

    def __post_init__(self) -> None:
        if self.sigma0 < 0 or self.sigma2 < 0:
            raise SensingError(
                f"noise sigmas must be >= 0 m; got sigma0={self.sigma0}, sigma2={self.sigma2}"
            )
        if self.baseline <= 0 or self.subpixel < 0:
            raise SensingError(
                f"baseline must be > 0 m and subpixel >= 0 px; got {self.baseline}, {self.subpixel}"
            )
        if not (0 < self.max_incidence <= math.pi / 2):
            raise SensingError(
                f"max_incidence must be in (0, π/2] radians; got {self.max_incidence}"
            )

    def sigma(self, z: np.ndarray) -> np.ndarray:
        """Axial noise σ in metres at z-depth ``z`` (metres), in z's float dtype."""
        z = np.asarray(z, dtype=np.result_type(z, np.float32))
        dz = z - z.dtype.type(self.z0)
        return z.dtype.type(self.sigma0) + z.dtype.type(self.sigma2) * dz * dz


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One rendered depth image.

    Attributes:
        depth: (H, W) float32 z-depth in the camera frame, metres; 0 = invalid.
        labels: (H, W) int16 label of the mesh each ray hit, ``NO_HIT`` (−1) for none. Labels are
            kept for pixels that the noise model invalidated (depth 0), so they describe the
            scene, not the measurement.
        view: the camera placement.
        known_labels: the labels of the renderer's meshes.
    """

    depth: np.ndarray
    labels: np.ndarray
    view: View
    known_labels: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        shape = self.view.intrinsics.shape
        if self.depth.shape != shape or self.labels.shape != shape:
            raise SensingError(
                f"depth and labels must have the camera's shape {shape}; got "
                f"{self.depth.shape} and {self.labels.shape}"
            )


@lru_cache(maxsize=8)
def _ray_norms(intr: Intrinsics) -> np.ndarray:
    n = np.linalg.norm(_rays(intr), axis=-1).astype(np.float32)
    n.setflags(write=False)
    return n


class DepthRenderer:
    """Raycasts depth images of a static set of labelled triangle meshes (world coordinates).

    Built once per scene; :meth:`render` is one vectorised ``cast_rays`` call per view.

    Args:
        meshes: ``(mesh, label)`` pairs, meshes in world coordinates (metres), label ≥ 0 and
            < 32768 (e.g. ``(table_mesh(), TABLE_LABEL), (obj, OBJECT_LABEL)``).
        noise: the sensor noise model used when ``render(noise=True)``.
        nthreads: open3d raycasting threads (0 = all cores).
    """

    def __init__(
        self,
        meshes: Sequence[tuple[trimesh.Trimesh, int]],
        noise: DepthNoise | None = None,
        nthreads: int = 0,
    ) -> None:
        if len(meshes) == 0:
            raise SensingError("DepthRenderer needs at least one (mesh, label) pair; got none")
        self.noise = DepthNoise() if noise is None else noise
        self.nthreads = int(nthreads)
        self._scene = o3d.t.geometry.RaycastingScene()
        ids, labels = [], []
        for i, item in enumerate(meshes):
            try:
                mesh, label = item
            except (TypeError, ValueError):
                raise SensingError(f"meshes[{i}] must be a (trimesh.Trimesh, int) pair") from None
            if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
                raise SensingError(f"meshes[{i}] must be a non-empty trimesh.Trimesh; got {mesh!r}")
            if not (0 <= int(label) < 32768):
                raise SensingError(f"meshes[{i}] label must be in [0, 32768); got {label}")
            t = o3d.t.geometry.TriangleMesh()
            t.vertex.positions = o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32))
            t.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
            ids.append(self._scene.add_triangles(t))
            labels.append(int(label))
        self._id_to_label = np.full(max(ids) + 2, NO_HIT, dtype=np.int16)
        self._id_to_label[np.asarray(ids)] = labels
        self.labels: tuple[int, ...] = tuple(sorted(set(labels)))

    def world_rays(self, view: View) -> np.ndarray:
        """(H, W, 6) float32 world rays ``[origin, direction]`` of ``view``; |dir_z in cam| = 1."""
        intr = view.intrinsics
        R = view.T_world_cam[:3, :3]
        ru = ((np.arange(intr.width) - intr.cx) / intr.fx).astype(np.float32)
        rv = ((np.arange(intr.height) - intr.cy) / intr.fy).astype(np.float32)
        rays = np.empty((intr.height, intr.width, 6), dtype=np.float32)
        rays[..., :3] = view.T_world_cam[:3, 3]
        for k in range(3):  # world axes: direction = ru·R[:, 0] + rv·R[:, 1] + R[:, 2]
            col = (ru * np.float32(R[k, 0]))[None, :] + np.float32(R[k, 2])
            rays[..., 3 + k] = col + (rv * np.float32(R[k, 1]))[:, None]
        return rays

    def render(
        self, view: View, rng: np.random.Generator | int | None = None, noise: bool = True
    ) -> DepthFrame:
        """Depth and label images of ``view``.

        Args:
            view: camera placement and intrinsics.
            rng: Generator or seed for the sensor noise (pass one for reproducible images).
            noise: apply :class:`DepthNoise`; False gives the exact z-depth (still 0 outside
                ``[near, far]`` and where nothing is hit).

        Returns:
            A :class:`DepthFrame`: depth (H, W) float32 metres, labels (H, W) int16.
        """
        if not isinstance(view, View):
            raise SensingError(f"render needs a View; got {type(view).__name__}")
        intr = view.intrinsics
        rays = self.world_rays(view)
        hit = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        # Direction has camera z = 1, so the hit parameter is the z-depth itself.
        z = hit["t_hit"].numpy()
        # INVALID_ID (2^32 − 1) clips onto the table's last slot, which holds NO_HIT.
        gid = np.minimum(hit["geometry_ids"].numpy(), len(self._id_to_label) - 1)
        labels = self._id_to_label[gid]
        if noise:
            z = self._apply_noise(z, rays, hit, view, as_generator(rng))
        # inf (no hit) and NaN fail both comparisons and read 0.
        depth = np.where((z >= intr.near) & (z <= intr.far), z, np.float32(0.0))
        return DepthFrame(depth, labels, view, self.labels)

    def hit_normals(
        self, view: View, rows: np.ndarray | None = None, cols: np.ndarray | None = None
    ) -> np.ndarray:
        """World-frame unit normals of the triangles ``view``'s rays hit, (H, W, 3) float32.

        ``rows`` (h,) and ``cols`` (w,) pick a pixel grid (e.g. ``crop_source_pixels``), giving
        (h, w, 3) and casting only those rays. The face normal follows the mesh's winding (it is
        not turned toward the camera); pixels whose ray hits nothing are 0; no sensor noise.
        """
        if not isinstance(view, View):
            raise SensingError(f"hit_normals needs a View; got {type(view).__name__}")
        rays = self.world_rays(view)
        if rows is not None or cols is not None:
            h, w = view.intrinsics.shape
            rows = np.arange(h) if rows is None else np.asarray(rows)
            cols = np.arange(w) if cols is None else np.asarray(cols)
            inside = [
                a.min(initial=0) >= 0 and a.max(initial=0) < n for a, n in ((rows, h), (cols, w))
            ]
            if not all(inside):
                raise SensingError(f"hit_normals rows/cols must lie in the {w}x{h} image")
            rays = np.ascontiguousarray(rays[np.ix_(rows, cols)])
        hit = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        n = hit["primitive_normals"].numpy().astype(np.float32, copy=True)
        n[~np.isfinite(hit["t_hit"].numpy())] = 0.0
        return n

    def _apply_noise(self, z, rays, hit, view, rng) -> np.ndarray:
        nm = self.noise
        n = hit["primitive_normals"].numpy()
        d = rays[..., 3:]
        dot = np.abs(n[..., 0] * d[..., 0] + n[..., 1] * d[..., 1] + n[..., 2] * d[..., 2])
        grazing = dot < np.float32(math.cos(nm.max_incidence)) * _ray_norms(view.intrinsics)
        # One draw per pixel, hit or not, so each pixel's noise depends only on the seed.
        zf = np.where(np.isfinite(z), z, np.float32(0.0))
        zn = zf + nm.sigma(zf).astype(np.float32) * rng.standard_normal(z.shape, np.float32)
        if nm.subpixel > 0:
            fb = np.float32(view.intrinsics.fx * nm.baseline)
            step = np.float32(nm.subpixel)
            disp = np.round(fb / (np.maximum(zn, np.float32(1e-6)) * step)) * step
            zn = fb / np.maximum(disp, np.float32(1e-9))
        return np.where(grazing | ~np.isfinite(z), np.float32(0.0), zn)
