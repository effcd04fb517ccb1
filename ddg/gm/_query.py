"""Query densities (paper eq. 7): a contact model transferred onto a new object's model.

Transfer (Monte Carlo convolution of M_i with O_new): K_Q draws of a pair (contact kernel c ~ w_c,
new feature x ~ uniform over O_new); the kernel's link pose is ``T_x · Rz(θ) · u_c`` and its weight
``N_2(r_x | r_c, σ_r)`` (curvature similarity), normalised to sum 1. θ is the frame ambiguity about
the normal: the principal directions (d1, d2) of a feature are only defined up to sign, so θ is
0 or π at random; where either feature is near-umbilic (|k1 − k2| < ``umbilic_threshold``) d1 is
arbitrary and θ is uniform in [0, 2π). This is our reading of the original, which turns the frame
about the normal.

Evaluation is truncated: with the antipodal pair written as ½e^{κ|q·μ|}(1 + e^{−2κ|q·μ|}), a pose
kernel is exp(−½ d²) times a constant, ``d² = ‖p − μ_p‖²/σ_p² + κ‖q − μ_q‖²`` for the sign of μ_q
nearer q (up to that small factor). So a cKDTree over ``(p/σ_p, √κ q)`` (every kernel stored with
+q and −q; queries canonical, w ≥ 0) finds the kernels that matter, in the exact kernel order. The
density sums the exact kernels of the ``query_neighbors`` nearest within ``query_cutoff`` (3
kernel units, i.e. 3 bandwidths: each kernel left out is < e^−4.5 of its peak); a pose with none
there sums its 8 nearest at any distance (the tail, so hill-climbing still has a slope; it
underestimates far from the kernels, by up to log(K/8)). Left out: kernels beyond the cutoff and
beyond the k nearest. Pairs whose weight is below ``min_relative_weight`` of the largest are
dropped at transfer (they carry < 1e-3 of the mass each and would only mislead the tail).

:class:`DensityIndex` holds many densities in one tree, so the search evaluates every (candidate,
link) pair of every grasp model in one call. Most of a search's evaluations (~80 %) are tail
poses, and an exact unbounded 7-D search is the costly part; the search may therefore find the
tail's 8 approximately (``GM1Params.query_tail_eps``: each within 1.5× the exact distance, so
the tail differs a little where it does at all); poses with a kernel within the cutoff are always
exact, and so is :meth:`QueryDensity.evaluate`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import logsumexp

from ddg.errors import ConfigError
from ddg.geometry import (
    antipodal_vmf_logpdf,
    as_generator,
    matrix_to_quat,
    quat_to_matrix,
    sample_antipodal_vmf,
)
from ddg.gm._contact import ContactModel
from ddg.gm._object_model import ObjectModel
from ddg.gm._params import GM1Params

__all__ = ["DensityIndex", "QueryDensity", "transfer"]

_LOG_2PI = float(np.log(2.0 * np.pi))
_TAIL_NEIGHBORS = 8  # nearest kernels summed beyond the cutoff (an unbounded search costs ~k)
_SEPARATION = 1e5  # kernel units between densities in a DensityIndex (500 m at σ_p = 5 mm)


@dataclasses.dataclass(eq=False)
class QueryDensity:
    """Q_i(s) = Σ_j w_j N_3(p | p_j, σ_p) Θ(q | q_j, κ), Σ w_j = 1 (eq. 7), world frame.

    Attributes:
        link: link name.
        positions: (K, 3) float64 kernel positions p_j, m.
        quats: (K, 4) float64 canonical (w ≥ 0) wxyz kernel orientations q_j.
        log_weights: (K,) float64 normalised log w_j.
        sigma_p: position bandwidth, m; kappa_q: orientation concentration.
        neighbors, cutoff: truncation of :meth:`evaluate` (see the module doc).
    """

    link: str
    positions: np.ndarray
    quats: np.ndarray
    log_weights: np.ndarray
    sigma_p: float
    kappa_q: float
    neighbors: int = 32
    cutoff: float = 3.0

    def __post_init__(self) -> None:
        k = len(self.log_weights)
        if k == 0 or self.positions.shape != (k, 3) or self.quats.shape != (k, 4):
            raise ConfigError(
                f"query density {self.link!r}: positions (K, 3), quats (K, 4), log_weights "
                f"(K,), K > 0; got {self.positions.shape}, {self.quats.shape}, ({k},)"
            )
        self._index: DensityIndex | None = None  # built on the first evaluation

    def __len__(self) -> int:
        return len(self.log_weights)

    @property
    def weights(self) -> np.ndarray:
        """(K,) float64 normalised weights w_j."""
        return np.exp(self.log_weights)

    def evaluate_pq(self, p, q) -> np.ndarray:
        """Log density at (..., 3) positions (m) and (..., 4) unit wxyz quaternions → (...,)."""
        p = np.asarray(p, dtype=np.float64)
        if self._index is None:
            self._index = DensityIndex([self])
        return self._index.evaluate_pq(np.zeros(p.shape[:-1], dtype=np.intp), p, q)

    def evaluate(self, T_world_link) -> np.ndarray:
        """Log density of link poses (..., 4, 4) → (...,) float64 (w.r.t. m³ × S³)."""
        T = np.asarray(T_world_link, dtype=np.float64)
        if T.shape[-2:] != (4, 4):
            raise ConfigError(f"T_world_link must be (..., 4, 4); got {T.shape}")
        return self.evaluate_pq(T[..., :3, 3], matrix_to_quat(T[..., :3, :3]))

    def evaluate_dense(self, T_world_link) -> np.ndarray:
        """Reference: the full sum over every kernel (slow; for tests and benchmarks)."""
        T = np.asarray(T_world_link, dtype=np.float64)
        p, q = T[..., :3, 3].reshape(-1, 3), matrix_to_quat(T[..., :3, :3]).reshape(-1, 4)
        lk = (
            self._log_n3
            - 0.5 * np.sum((p[:, None] - self.positions) ** 2, -1) / self.sigma_p**2
            + antipodal_vmf_logpdf(q[:, None], self.quats, self.kappa_q)
            + self.log_weights
        )
        return logsumexp(lk, axis=1).reshape(T.shape[:-2])

    @property
    def _log_n3(self) -> float:
        return float(-3.0 * np.log(self.sigma_p) - 1.5 * _LOG_2PI)

    def sample(self, rng, n: int) -> np.ndarray:
        """(n, 4, 4) float64 link poses drawn from Q; ``rng`` a Generator or seed."""
        g = as_generator(rng)
        j = g.choice(len(self), size=int(n), p=self.weights / self.weights.sum())
        T = np.zeros((int(n), 4, 4))
        T[:, :3, 3] = self.positions[j] + self.sigma_p * g.standard_normal((int(n), 3))
        T[:, :3, :3] = quat_to_matrix(sample_antipodal_vmf(g, self.quats[j], self.kappa_q))
        T[:, 3, 3] = 1.0
        return T


class DensityIndex:
    """Truncated evaluation of several query densities (one σ_p, κ and truncation) at once.

    One cKDTree holds every density's kernels at ``(p/σ_p, √κ q)`` and ``(p/σ_p, −√κ q)``,
    density d shifted by ``d · _SEPARATION`` along the first axis, so a query tagged d only ever
    meets d's kernels (the separation, 500 m in position, is beyond any pose a search reaches).
    Values are those of each density's own :meth:`QueryDensity.evaluate_pq`; queries sorted by
    density run fastest (the tree is walked in memory order).

    Args:
        densities: the query densities; they must share sigma_p, kappa_q, neighbors and cutoff.
    """

    def __init__(self, densities: list[QueryDensity]) -> None:
        if not densities:
            raise ConfigError("DensityIndex needs at least one query density")
        d0 = densities[0]
        key = (d0.sigma_p, d0.kappa_q, d0.neighbors, d0.cutoff)
        for d in densities[1:]:
            if (d.sigma_p, d.kappa_q, d.neighbors, d.cutoff) != key:
                raise ConfigError(
                    f"query densities {d0.link!r} and {d.link!r} differ in (sigma_p, kappa_q, "
                    f"neighbors, cutoff): {key} vs {(d.sigma_p, d.kappa_q, d.neighbors, d.cutoff)}"
                )
        self.sigma_p, self.kappa_q, self.neighbors, self.cutoff = key
        self.positions = np.concatenate([d.positions for d in densities])
        self.quats = np.concatenate([d.quats for d in densities])
        self.log_weights = np.concatenate([d.log_weights for d in densities])
        sizes = np.array([len(d) for d in densities])
        sq = np.sqrt(self.kappa_q)
        density = np.repeat(np.arange(len(densities)), sizes)
        kern = np.tile(np.arange(len(density)), 2)
        q = np.concatenate([self.quats, -self.quats])
        z = np.concatenate([self.positions[kern] / self.sigma_p, sq * q], axis=1)
        z[:, 0] += _SEPARATION * density[kern]
        self._tree_kernel = np.concatenate([kern, [-1]])
        self._tree = cKDTree(z, leafsize=32, balanced_tree=False)  # ~10 % faster queries here
        self._k = int(min(self.neighbors, sizes.min()))
        self._k_tail = int(min(_TAIL_NEIGHBORS, sizes.min()))
        e = np.array([1.0, 0.0, 0.0, 0.0])
        # log C_4(κ): Θ at its mode, less its cosh factor log((1 + e^{−2κ}) / 2).
        self._log_c4 = float(antipodal_vmf_logpdf(e, e, self.kappa_q)) - float(
            np.log1p(np.exp(-2.0 * self.kappa_q)) - np.log(2.0)
        )
        self._log_n3 = d0._log_n3

    def _log_kernel(self, p: np.ndarray, q: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Exact log w_j K_j at (M, 3), (M, 4) for kernel indices j (M, ...) → (M, ...)."""
        extra = (1,) * (j.ndim - 1)
        p, q = p.reshape(len(p), *extra, 3), q.reshape(len(q), *extra, 4)
        d2 = np.sum((p - self.positions[j]) ** 2, axis=-1) / self.sigma_p**2
        t = np.minimum(np.abs(np.sum(q * self.quats[j], axis=-1)), 1.0)
        k = self.kappa_q
        log_theta = self._log_c4 + k * (t - 1.0) + np.log1p(np.exp(-2.0 * k * t)) - np.log(2.0)
        return self._log_n3 - 0.5 * d2 + log_theta + self.log_weights[j]

    def evaluate_pq(self, which, p, q, tail_eps: float = 0.0) -> np.ndarray:
        """Log density of density ``which`` (...,) int at (..., 3) positions (m) and (..., 4)
        unit wxyz quaternions → (...,) float64.

        ``tail_eps`` > 0 finds the tail's kernels by an approximate search (cKDTree ``eps``:
        the i-th found is within (1 + eps) × the distance of the exact i-th nearest), so a tail
        value may differ from the exact one; poses with a kernel within the cutoff stay exact."""
        p = np.asarray(p, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        lead = p.shape[:-1]
        p, q = p.reshape(-1, 3), q.reshape(-1, 4)
        q = np.where(q[:, :1] < 0.0, -q, q)
        z = np.concatenate([p / self.sigma_p, np.sqrt(self.kappa_q) * q], axis=1)
        z[:, 0] += _SEPARATION * np.asarray(which).reshape(-1)
        # The bounded search first, on every pose: the kernels within the cutoff, summed
        # exactly. Only poses with none there (the search ends early for them) take the tail
        # search, the nearest few kernels wherever they are.
        _, idx = self._tree.query(z, k=self._k, distance_upper_bound=self.cutoff)
        j = self._tree_kernel[idx.reshape(len(z), self._k)]
        row, col = np.nonzero(j >= 0)  # the few kernels found, grouped by row
        out = np.empty(len(z))
        if len(row):
            lk = self._log_kernel(p[row], q[row], j[row, col])
            start = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
            m = np.maximum.reduceat(lk, start)
            s = np.add.reduceat(np.exp(lk - np.repeat(m, np.diff(np.r_[start, len(row)]))), start)
            out[row[start]] = np.log(s) + m
        far = np.ones(len(z), dtype=bool)
        far[row] = False
        far = np.flatnonzero(far)
        if len(far):
            kf = self._k_tail
            _, i1 = self._tree.query(z[far], k=kf, eps=tail_eps)
            i1 = i1.reshape(len(far), kf)
            out[far] = _lse(self._log_kernel(p[far], q[far], self._tree_kernel[i1]))
        return out.reshape(lead)


def _lse(a: np.ndarray) -> np.ndarray:
    """log Σ exp over the last axis of (M, k), −inf rows allowed (numpy; scipy's is slower here)."""
    m = np.max(a, axis=1, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(a - m), axis=1)) + m[:, 0]


def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (4, 4))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = R[..., 3, 3] = 1.0
    return R


def transfer(
    cm: ContactModel, om: ObjectModel, rng, params: GM1Params | None = None
) -> QueryDensity:
    """Query density of contact model ``cm`` on object model ``om`` (see the module doc).

    Args:
        cm: a learned contact model.
        om: the new object's model (world frame).
        rng: Generator or seed.
        params: K_Q, σ_p, κ, σ_r, the umbilic threshold and the evaluation truncation.
    """
    params = params or GM1Params()
    g = as_generator(rng)
    n = params.n_query_kernels
    c = g.choice(len(cm), size=n, p=cm.weights / cm.mass)
    x = g.integers(len(om), size=n)
    dr = om.curvatures[x] - cm.curvatures[c]
    log_w = -0.5 * np.sum(dr**2, axis=1) / params.sigma_r**2
    aniso = np.minimum(
        np.abs(om.curvatures[x, 0] - om.curvatures[x, 1]),
        np.abs(cm.curvatures[c, 0] - cm.curvatures[c, 1]),
    )
    flip = np.pi * (g.random(n) < 0.5)
    theta = np.where(aniso < params.umbilic_threshold, 2.0 * np.pi * g.random(n), flip)
    keep = log_w >= log_w.max() + np.log(params.min_relative_weight)
    x, c, theta, log_w = x[keep], c[keep], theta[keep], log_w[keep]
    T = om.frames[x] @ _rot_z(theta) @ cm.u[c]
    return QueryDensity(
        link=cm.link,
        positions=T[:, :3, 3].copy(),
        quats=matrix_to_quat(T[:, :3, :3]),
        log_weights=log_w - logsumexp(log_w),
        sigma_p=params.sigma_p,
        kappa_q=params.kappa_q,
        neighbors=params.query_neighbors,
        cutoff=params.query_cutoff,
    )
