"""GM2's distance between contact models (paper, "Clustering Contact Models"; Kopicki et al.
2019): a quick asymmetric divergence, a symmetric distance built on it, and the same divergence
between a contact model and the contact a link pose would make on a new object.

A contact model is read as the density of object features around its link, in the link's frame:
each kernel j of ``ContactModel`` holds ``u_j = T_feature_link``, so ``u_j⁻¹`` places feature j
(position, outward normal) in the link frame, with its curvatures r_j and weight w_j. A
:class:`ContactSketch` keeps at most ``max_kernels`` of them (a draw by weight, then equal
weights: a Monte Carlo estimate of the expectation below).

Readings (the paper names the three pieces but not their formulas):

- **Divergence** ``D(A‖B) = Σ_a w_a min(min_b d²(a, b), c²)``, the nearest-kernel ("matched")
  approximation of KL(A‖B) between two kernel density estimates with one bandwidth (KL of two
  Gaussians of one covariance is ½d²; we keep d², so ½D is the KL estimate), truncated at
  ``c² = cutoff²`` so a kernel with no partner costs a bounded amount. Quick: a k-d tree finds
  each kernel's ``_NEAREST`` nearest partners in position, the full d² picks among them.
- **Kernel distance** ``d² = ‖p_a − p_b‖²/σ_p² + 2(1 − n_a·n_b)/σ_n² + ‖r_a − r_b‖²/σ_r²``:
  GM1's position and curvature bandwidths; the normal's angle rather than the full frame, since
  a feature's principal directions are defined only up to sign (``_query.py``).
- **Symmetric distance** ``S(A, B) = ½(D(A‖B) + D(B‖A))``.
- **Contact at a pose**: the sketch of A placed at link pose T (world frame) against the new
  object's features, ``D(A‖O | T)``: how much of the demonstrated contact the link would find.
  GM2 weights its query kernels and scores its candidates by it (``_gm2.py``).
"""

from __future__ import annotations

import dataclasses
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from ddg.errors import ConfigError
from ddg.geometry import invert
from ddg.gm._contact import ContactModel
from ddg.gm._object_model import ObjectModel

__all__ = ["ContactSketch", "contact_distance_matrix", "divergence", "divergence_at_poses"]

_NEAREST = 2  # partners nearest in position among which the full kernel distance picks


@dataclasses.dataclass(frozen=True)
class KernelScales:
    """Bandwidths of the kernel distance: σ_p (m), σ_n (rad), σ_r (1/m), and the cutoff c."""

    sigma_p: float
    sigma_n: float
    sigma_r: float
    cutoff: float

    def __post_init__(self) -> None:
        for f in ("sigma_p", "sigma_n", "sigma_r", "cutoff"):
            if not getattr(self, f) > 0:
                raise ConfigError(f"KernelScales.{f} must be > 0; got {getattr(self, f)!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class ContactSketch:
    """Features of a contact model in its link's frame, equal weights.

    Attributes:
        link: link name.
        points: (K, 3) float64 feature positions in the link frame, m.
        normals: (K, 3) float64 unit outward normals in the link frame.
        curvatures: (K, 2) float64 principal curvatures, 1/m.
    """

    link: str
    points: np.ndarray
    normals: np.ndarray
    curvatures: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @classmethod
    def of(cls, cm: ContactModel, max_kernels: int, rng) -> ContactSketch:
        """Sketch of ``cm``: all its kernels when K ≤ max_kernels, else a draw by weight."""
        T_link_feature = invert(np.asarray(cm.u, np.float64))
        k = len(cm)
        if k <= max_kernels:
            j = np.arange(k)
        else:
            j = np.sort(rng.choice(k, size=max_kernels, replace=False, p=cm.weights / cm.mass))
        return cls(cm.link, T_link_feature[j, :3, 3].copy(), T_link_feature[j, :3, 2].copy(),
                   np.asarray(cm.curvatures, np.float64)[j].copy())  # fmt: skip

    @cached_property
    def tree(self) -> cKDTree:
        """cKDTree over the link-frame feature positions."""
        return cKDTree(self.points)


def _matched(pa, na, ra, pb, nb, rb, tree: cKDTree, s: KernelScales) -> np.ndarray:
    """(..., K) truncated min d² of each kernel a (rows of pa (..., K, 3)) over the partners b."""
    k = min(_NEAREST, len(pb))
    _, idx = tree.query(pa.reshape(-1, 3), k=k)
    idx = idx.reshape(*pa.shape[:-1], k)
    d2 = (
        np.sum((pa[..., None, :] - pb[idx]) ** 2, axis=-1) / s.sigma_p**2
        + 2.0 * (1.0 - np.sum(na[..., None, :] * nb[idx], axis=-1)) / s.sigma_n**2
        + np.sum((ra[..., None, :] - rb[idx]) ** 2, axis=-1) / s.sigma_r**2
    )
    return np.minimum(d2.min(axis=-1), s.cutoff**2)


def divergence(a: ContactSketch, b: ContactSketch, scales: KernelScales) -> float:
    """D(a‖b): mean over a's kernels of the truncated nearest kernel distance² to b's."""
    m = _matched(a.points, a.normals, a.curvatures, b.points, b.normals, b.curvatures, b.tree,
                 scales)  # fmt: skip
    return float(m.mean())


def contact_distance_matrix(sketches: list[ContactSketch], scales: KernelScales) -> np.ndarray:
    """(n, n) symmetric S(a, b) = ½(D(a‖b) + D(b‖a)) between contact models of one link."""
    n = len(sketches)
    d = np.zeros((n, n))
    for i in range(n):  # n ≤ demonstrations × views of one link: tens
        for j in range(n):
            if i != j:
                d[i, j] = divergence(sketches[i], sketches[j], scales)
    return 0.5 * (d + d.T)


def divergence_at_poses(
    a: ContactSketch, T_world_link: np.ndarray, om: ObjectModel, scales: KernelScales
) -> np.ndarray:
    """(N,) D(a‖O | T): sketch ``a`` placed at each link pose (N, 4, 4) against the object's
    features (world frame): 0 where every demonstrated feature finds its like, up to c²."""
    T = np.asarray(T_world_link, np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ConfigError(f"T_world_link must be (N, 4, 4); got {T.shape}")
    R, t = T[:, :3, :3], T[:, :3, 3]
    p = np.einsum("nij,kj->nki", R, a.points) + t[:, None]
    n = np.einsum("nij,kj->nki", R, a.normals)
    r = np.broadcast_to(a.curvatures, (len(T), *a.curvatures.shape))
    m = _matched(p, n, r, om.points, om.normals, om.curvatures, om.tree, scales)
    return m.mean(axis=-1)
