"""Object model (paper eq. 1-2): surface features x = (p, q, r) of a cloud and their KDE."""

from __future__ import annotations

import dataclasses
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from ddg.errors import SensingError
from ddg.geometry import (
    antipodal_vmf_logpdf,
    gaussian_logpdf,
    kde_logpdf,
    quat_normalize,
    quat_to_matrix,
)
from ddg.gm._params import GM1Params
from ddg.sensing import estimate_features

__all__ = ["ObjectModel", "check_cloud", "object_model"]


@dataclasses.dataclass(frozen=True, eq=False)
class ObjectModel:
    """Valid surface features of a cloud, world frame; equal weights 1/K_O (eq. 1).

    Attributes:
        points: (K, 3) float64 feature positions p, m.
        quats: (K, 4) float64 wxyz orientations q (columns d1, d2, n), w ≥ 0.
        curvatures: (K, 2) float64 principal curvatures r = (k1, k2), 1/m.
        view: (K,) int index of the viewpoint each feature was computed from.
        viewpoints: (V, 3) float64 camera positions, m.
    """

    points: np.ndarray
    quats: np.ndarray
    curvatures: np.ndarray
    view: np.ndarray
    viewpoints: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @cached_property
    def frames(self) -> np.ndarray:
        """(K, 4, 4) float64 T_world_feature."""
        T = np.zeros((len(self), 4, 4))
        T[:, :3, :3] = quat_to_matrix(self.quats)
        T[:, :3, 3] = self.points
        T[:, 3, 3] = 1.0
        return T

    @property
    def normals(self) -> np.ndarray:
        """(K, 3) unit outward normals (towards the camera that saw each feature)."""
        return self.frames[:, :3, 2]

    @cached_property
    def tree(self) -> cKDTree:
        """cKDTree over the feature positions."""
        return cKDTree(self.points)

    def logpdf(self, p, q, r, params: GM1Params | None = None, k: int = 32) -> np.ndarray:
        """Log of eq. 1 at (M, 3) positions, (M, 4) quaternions, (M, 2) curvatures.

        Sums the ``k`` kernels nearest in position (the rest lie ≳ 3σ_p away for k = 32 on a
        3 mm feature grid); returns (M,) float64, density w.r.t. m³ × S³ × (1/m)².
        """
        params = params or GM1Params()
        p, q, r = (np.atleast_2d(np.asarray(a, dtype=np.float64)) for a in (p, q, r))
        k = min(k, len(self))
        _, idx = self.tree.query(p, k=k)
        idx = idx.reshape(len(p), k)
        logk = (
            gaussian_logpdf(p[:, None], self.points[idx], params.sigma_p)
            + antipodal_vmf_logpdf(q[:, None], self.quats[idx], params.kappa_q)
            + gaussian_logpdf(r[:, None], self.curvatures[idx], params.sigma_r)
        )
        return kde_logpdf(logk) + np.log(k) - np.log(len(self))


def check_cloud(points, params: GM1Params, what: str = "cloud") -> np.ndarray:
    """(N, 3) float64 copy of ``points``; an empty, malformed or small cloud is a SensingError."""
    p = np.asarray(points)
    minimum = max(params.min_cloud_points, params.min_contact_points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SensingError(f"{what} must have shape (N, 3) metres; got {p.shape}")
    if len(p) < minimum:
        raise SensingError(
            f"{what} has {len(p)} points; GM1 needs at least {minimum} "
            f"(max of min_cloud_points={params.min_cloud_points} and "
            f"min_contact_points={params.min_contact_points})"
        )
    if not np.all(np.isfinite(p)):
        raise SensingError(f"{what} contains {int(np.sum(~np.isfinite(p).all(1)))} non-finite rows")
    return p.astype(np.float64)


def object_model(
    points,
    viewpoints,
    view_index=None,
    params: GM1Params | None = None,
) -> ObjectModel:
    """Object model of a cloud seen from one or several cameras.

    Args:
        points: (N, 3) float world points, m.
        viewpoints: (3,) or (V, 3) camera positions, m; normals face the camera that saw a point.
        view_index: (N,) int, which viewpoint saw each point (required when V > 1).
        params: feature radius and voxel come from here.

    Features are estimated per view, so each normal is oriented by its own camera.
    """
    params = params or GM1Params()
    p = check_cloud(points, params)
    vps = np.atleast_2d(np.asarray(viewpoints, dtype=np.float64))
    if vps.ndim != 2 or vps.shape[1] != 3 or len(vps) == 0:
        raise SensingError(f"viewpoints must be (3,) or (V, 3) metres; got {np.shape(viewpoints)}")
    if view_index is None:
        if len(vps) > 1:
            raise SensingError(f"{len(vps)} viewpoints need a view_index (N,) for the points")
        view_index = np.zeros(len(p), dtype=int)
    view_index = np.asarray(view_index)
    if view_index.shape != (len(p),):
        raise SensingError(f"view_index must be ({len(p)},); got {view_index.shape}")
    parts = []
    for v in range(len(vps)):  # a handful of views, not points
        sel = view_index == v
        if sel.sum() < 10:
            continue
        f = estimate_features(
            p[sel], radius=params.feature_radius, viewpoint=vps[v], query_voxel=params.feature_voxel
        ).compact()
        parts.append((f, v))
    n = sum(len(f) for f, _ in parts)
    if n < params.min_contact_points:
        raise SensingError(
            f"cloud of {len(p)} points gave {n} valid surface features; GM1 needs at least "
            f"{params.min_contact_points}"
        )
    return ObjectModel(
        points=np.concatenate([f.points for f, _ in parts]).astype(np.float64),
        quats=quat_normalize(np.concatenate([f.q_wxyz for f, _ in parts]).astype(np.float64)),
        curvatures=np.concatenate([f.r for f, _ in parts]).astype(np.float64),
        view=np.concatenate([np.full(len(f), v) for f, v in parts]),
        viewpoints=vps,
    )
