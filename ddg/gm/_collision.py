"""Penetration expert: hand points behind the observed surface or under the table are penalised.

A single view sees only the front of an object, so "inside" is read locally: a point is inside by
depth d when its nearest cloud feature p (normal n towards the camera) has d = −(x − p)·n in
(0, ``max_depth``] and the point lies within ``lateral`` of p's normal line (beyond the cloud's
edge nothing is known). Depths are precomputed on a voxel grid around the cloud, so a look-up is
index arithmetic. The penalty is −Σ (d/σ)² over the hand points, plus the same for the depth
below ``table_z``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ddg.gm._object_model import ObjectModel
from ddg.gm._params import GM1Params
from ddg.hands import Hand, link_meshes

__all__ = ["PenetrationGrid", "hand_points"]


def _farthest_points(v: np.ndarray, n: int) -> np.ndarray:
    """n of the points v (M, 3) spread by farthest-point sampling from the first (deterministic)."""
    n = min(n, len(v))
    idx = [0]
    d = np.linalg.norm(v - v[0], axis=1)
    for _ in range(n - 1):  # a dozen points per link, once per hand
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[idx[-1]], axis=1))
    return v[idx]


def hand_points(hand: Hand, params: GM1Params) -> tuple[np.ndarray, np.ndarray]:
    """Collision sample points of every link: ((P, 3) link-frame points, m; (P,) link index)."""
    meshes = link_meshes(hand, "collision")
    pts, owner = [], []
    for i, name in enumerate(hand.links):
        m = meshes[name]
        if len(m.vertices) == 0:
            continue
        n = params.points_palm if name == hand.spec.palm else params.points_per_link
        p = _farthest_points(np.asarray(m.vertices, dtype=np.float64), n)
        pts.append(p)
        owner.append(np.full(len(p), i))
    return np.concatenate(pts), np.concatenate(owner)


@dataclasses.dataclass(frozen=True, eq=False)
class PenetrationGrid:
    """Depth behind the observed surface, m, on a grid: ``depth[i, j, k]`` at cell
    ``origin + (i, j, k) · voxel`` (cell corners; look-ups take the nearest cell)."""

    origin: np.ndarray
    voxel: float
    depth: np.ndarray
    sigma: float
    table_z: float

    @classmethod
    def build(cls, om: ObjectModel, params: GM1Params, lateral: float | None = None):
        """Grid over the cloud's bounding box grown by ``max_depth`` + one voxel."""
        lateral = 2.0 * params.feature_voxel if lateral is None else lateral
        v = params.grid_voxel
        pad = params.max_depth + v
        lo = om.points.min(axis=0) - pad
        shape = np.ceil((om.points.max(axis=0) + pad - lo) / v).astype(int) + 1
        axes = [lo[i] + v * np.arange(shape[i]) for i in range(3)]
        c = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        dist, j = om.tree.query(c, k=1, distance_upper_bound=params.max_depth + lateral)
        hit = np.isfinite(dist)
        depth = np.zeros(len(c))
        rel = c[hit] - om.points[j[hit]]
        d = -np.sum(rel * om.normals[j[hit]], axis=1)
        lat2 = np.sum(rel**2, axis=1) - d**2
        depth[hit] = np.where((d > 0) & (d <= params.max_depth) & (lat2 < lateral**2), d, 0.0)
        return cls(lo, v, depth.reshape(shape), params.sigma_penetration, params.table_z)

    def __post_init__(self) -> None:
        # A zero border round the grid: indices clipped into it read "outside" as depth 0.
        padded = np.pad(np.asarray(self.depth, dtype=np.float64), 1)
        object.__setattr__(self, "_flat", padded.ravel())
        object.__setattr__(self, "_strides", np.array([padded.shape[1] * padded.shape[2],
                                                       padded.shape[2], 1]))  # fmt: skip
        object.__setattr__(self, "_top", np.array(padded.shape) - 1)

    def lookup(self, x: np.ndarray) -> np.ndarray:
        """Depth (...,) m at world points x (..., 3); 0 outside the grid."""
        ijk = np.rint((x - self.origin) / self.voxel).astype(np.int64) + 1
        ijk = np.clip(ijk, 0, self._top)
        return self._flat[ijk @ self._strides]

    def penalty(self, x: np.ndarray) -> np.ndarray:
        """−Σ_p (d_p/σ)² over the point axis of world points (..., P, 3) → (...,)."""
        d_obj = self.lookup(x)
        d_tab = np.maximum(self.table_z - x[..., 2], 0.0)
        return -np.sum(d_obj**2 + d_tab**2, axis=-1) / self.sigma**2
