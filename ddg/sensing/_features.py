"""Per-point surface features x = (p, q, r) of the paper's object model (eq. 1), vectorised.

For each point: a normal, principal curvatures k1 ≥ k2 and their directions d1, d2, and the
orientation q = rotation with columns (d1, d2, n). Computed from a local quadric fit:

1. Support: the cloud is averaged into ``support_voxel`` cubes (voxel centroids). A depth
   cloud at 0.5 m has ~1 point per mm², so a 15 mm ball holds ~900 raw points; the voxel
   support keeps the ball's extent while capping its size (and it averages sensor noise).
2. Neighbourhood: the ``max_neighbors`` nearest support points within ``radius`` (cKDTree,
   padded to a fixed K and masked).
3. PCA of the neighbourhood → a provisional normal, oriented towards ``viewpoint``.
4. Least squares ``h = a x² + b xy + c y² + d x + e y + f`` in the PCA frame centred at the
   point; shape operator ``S = I⁻¹ II`` of the fitted surface at (0, 0); its eigenpairs are the
   principal curvatures and directions; the output normal is the fitted surface's normal.

Sign convention: curvature is positive where the surface bends away from its normal, so a
convex surface seen from outside (normal pointing out, towards the camera) has k > 0: a sphere
of radius r gives k1 = k2 = +1/r, the outside of a cylinder (1/r, 0), the inside of a mug
negative values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ddg.errors import SensingError
from ddg.geometry import matrix_to_quat
from ddg.sensing._cloud import _voxel_keys, voxel_downsample

__all__ = ["Features", "estimate_features", "voxel_centroids"]


@dataclass(frozen=True, eq=False)
class Features:
    """Surface features of N points (world frame if the points were).

    Points with fewer than ``min_neighbors`` support points in their ball, or a degenerate
    (line-like) neighbourhood, have ``valid = False`` and NaN in every other per-point field;
    use :meth:`compact` to drop them.

    Attributes:
        points: (N, 3) float32 positions p, metres.
        normals: (N, 3) float32 unit normals n (towards the viewpoint when one was given).
        k1, k2: (N,) float32 principal curvatures, k1 ≥ k2, 1/m (convex → positive).
        d1, d2: (N, 3) float32 unit principal directions of k1 and k2, tangent, d1 × d2 = n.
        q_wxyz: (N, 4) float32 orientation q: the rotation with columns (d1, d2, n), w ≥ 0.
        valid: (N,) bool.
        n_neighbors: (N,) int32 support points used for each fit.
        index: (N,) int64 row of each point in the cloud given to :func:`estimate_features`.
    """

    points: np.ndarray
    normals: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    q_wxyz: np.ndarray
    valid: np.ndarray
    n_neighbors: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @property
    def r(self) -> np.ndarray:
        """(N, 2) float32 principal curvatures (k1, k2), 1/m: the paper's r."""
        return np.stack([self.k1, self.k2], axis=1)

    @property
    def mean_curvature(self) -> np.ndarray:
        """(N,) float32 H = (k1 + k2) / 2, 1/m."""
        return 0.5 * (self.k1 + self.k2)

    @property
    def gaussian_curvature(self) -> np.ndarray:
        """(N,) float32 K = k1 · k2, 1/m²."""
        return self.k1 * self.k2

    def compact(self) -> Features:
        """The same features restricted to the valid points."""
        m = self.valid
        return Features(*(getattr(self, f)[m] for f in self.__dataclass_fields__))


def voxel_centroids(points: np.ndarray, voxel: float) -> np.ndarray:
    """(M, 3) float64 centroids of the points in each occupied ``voxel``-metre cube."""
    _, inv, counts = np.unique(_voxel_keys(points, voxel), return_inverse=True, return_counts=True)
    out = np.empty((len(counts), 3))
    for j in range(3):  # three coordinates, not points
        out[:, j] = np.bincount(inv, weights=points[:, j]) / counts
    return out


def _check_points(points) -> np.ndarray:
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SensingError(f"points must have shape (N, 3); got {p.shape}")
    if len(p) == 0:
        raise SensingError("cannot estimate features of an empty cloud (0 points)")
    if not np.all(np.isfinite(p)):
        raise SensingError(f"points contain {int(np.sum(~np.isfinite(p).all(1)))} non-finite rows")
    return p.astype(np.float64)


def estimate_features(
    points,
    radius: float = 0.015,
    viewpoint=None,
    max_neighbors: int = 32,
    min_neighbors: int = 10,
    support_voxel: float | None = None,
    query_voxel: float | None = None,
    workers: int = 1,
) -> Features:
    """Normals, principal curvatures/directions and orientation frames of a point cloud.

    Args:
        points: (N, 3) float points, metres.
        radius: neighbourhood radius, metres.
        viewpoint: (3,) camera position in the points' frame; normals face it. Without it,
            normals point away from the cloud's centroid (right for convex objects only).
        max_neighbors: cap K on support points per neighbourhood (nearest first).
        min_neighbors: fewer support points than this → ``valid = False`` (quadric has 6
            unknowns).
        support_voxel: voxel edge of the support cloud, metres; default ``radius / 3`` (≈ 25
            support points in a full ball); 0 uses the raw points as support.
        query_voxel: when given (metres), features are computed only for one input point per
            voxel of this size (:func:`voxel_downsample`; ``Features.index`` says which);
            the support still uses every point. 3 mm kept 1 point in 3–4 of the benchmark's
            mug views (median 9.8 k → 2.7 k) and bounds the per-view cost.
        workers: cKDTree query threads.

    Returns:
        :class:`Features` for every input point, or for the ``query_voxel`` representatives
        (see its docstring for the invalid ones).
    """
    p = _check_points(points)
    if not radius > 0:
        raise SensingError(f"radius must be > 0 metres; got {radius}")
    if not 6 <= min_neighbors <= max_neighbors:
        raise SensingError(
            f"need 6 <= min_neighbors <= max_neighbors; got {min_neighbors}, {max_neighbors}"
        )
    if len(p) < min_neighbors:
        raise SensingError(
            f"cloud has {len(p)} points; at least min_neighbors={min_neighbors} are needed"
        )
    if viewpoint is not None:
        viewpoint = np.asarray(viewpoint, dtype=np.float64)
        if viewpoint.shape != (3,) or not np.all(np.isfinite(viewpoint)):
            raise SensingError(f"viewpoint must be a finite (3,) point; got {viewpoint!r}")
    if query_voxel is not None:
        if not query_voxel > 0:
            raise SensingError(f"query_voxel must be > 0 metres or None; got {query_voxel}")
        index = voxel_downsample(p, query_voxel)
    else:
        index = np.arange(len(p))
    pts = p[index]
    voxel = radius / 3.0 if support_voxel is None else float(support_voxel)
    support = voxel_centroids(p, voxel) if voxel > 0 else p
    k = min(max_neighbors, len(support))
    dist, idx = cKDTree(support).query(pts, k=k, distance_upper_bound=radius, workers=workers)
    dist, idx = dist.reshape(len(pts), k), idx.reshape(len(pts), k)
    mask = np.isfinite(dist)
    count = mask.sum(axis=1)
    w = mask.astype(np.float64)[..., None]
    # Padding rows (index len(support)) are masked out by w.
    q = np.take(np.vstack([support, np.zeros((1, 3))]), idx, axis=0)

    cnt = np.maximum(count, 1)[:, None]
    centroid = np.matmul(w.transpose(0, 2, 1), q)[:, 0] / cnt
    dq = (q - centroid[:, None]) * w
    cov = np.matmul(dq.transpose(0, 2, 1), dq) / cnt[..., None]
    evals, evecs = np.linalg.eigh(cov)
    n0, t1 = evecs[:, :, 0], evecs[:, :, 2]
    ref = (viewpoint - pts) if viewpoint is not None else (pts - p.mean(axis=0))
    n0 = n0 * np.where(np.einsum("nj,nj->n", n0, ref) < 0, -1.0, 1.0)[:, None]
    t2 = np.cross(n0, t1)
    # Line-like neighbourhoods (aspect > 100:1) leave the quadric's cross terms unconstrained.
    flat_ok = evals[:, 1] > 1e-4 * np.maximum(evals[:, 2], 1e-30)
    valid = (count >= min_neighbors) & flat_ok

    # Quadric fit in radius-scaled local coordinates for a well-conditioned 6×6 system.
    frame = np.stack([t1, t2, n0], axis=-1)
    loc = np.matmul(q - pts[:, None], frame) / radius
    x, y, h = loc[..., 0], loc[..., 1], loc[..., 2]
    A = np.empty(x.shape + (6,))
    A[..., 0], A[..., 1], A[..., 2] = x * x, x * y, y * y
    A[..., 3], A[..., 4], A[..., 5] = x, y, 1.0
    A *= w
    At = A.transpose(0, 2, 1)
    AtA = np.matmul(At, A) + 1e-9 * np.eye(6)
    Atb = np.matmul(At, h[..., None] * w)
    AtA[~valid] = np.eye(6)
    coef = np.linalg.solve(AtA, Atb)[..., 0]
    a, b, c = (coef[:, i] / radius for i in range(3))
    gx, gy = coef[:, 3], coef[:, 4]

    # Fundamental forms of the graph surface at the origin; curvature sign flipped (convex > 0).
    wn = np.sqrt(1.0 + gx * gx + gy * gy)
    I = np.stack([1 + gx * gx, gx * gy, gx * gy, 1 + gy * gy], axis=-1).reshape(-1, 2, 2)
    II = -np.stack([2 * a, b, b, 2 * c], axis=-1).reshape(-1, 2, 2) / wn[:, None, None]
    L = np.linalg.cholesky(I)
    Linv = np.linalg.inv(L)
    C = Linv @ II @ np.swapaxes(Linv, 1, 2)
    kv, kw = np.linalg.eigh(0.5 * (C + np.swapaxes(C, 1, 2)))
    v1 = np.einsum("nji,nj->ni", Linv, kw[:, :, 1])  # L⁻ᵀ w: principal direction in (x, y)
    n_fit = (n0 - gx[:, None] * t1 - gy[:, None] * t2) / wn[:, None]
    d1 = v1[:, :1] * (t1 + gx[:, None] * n0) + v1[:, 1:] * (t2 + gy[:, None] * n0)
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = np.cross(n_fit, d1)

    R = np.stack([d1, d2, n_fit], axis=-1)
    quat = np.full((len(pts), 4), np.nan)
    if valid.any():
        quat[valid] = matrix_to_quat(R[valid])

    def out(arr):
        arr = np.asarray(arr, dtype=np.float32).copy()
        arr[~valid] = np.nan
        return arr

    return Features(
        points=pts.astype(np.float32),
        normals=out(n_fit),
        k1=out(kv[:, 1]),
        k2=out(kv[:, 0]),
        d1=out(d1),
        d2=out(d2),
        q_wxyz=out(quat),
        valid=valid,
        n_neighbors=count.astype(np.int32),
        index=index.astype(np.int64),
    )
