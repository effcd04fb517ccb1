"""Affinity propagation (Frey & Dueck, Science 2007), the clustering GM2 uses for contact models.

Written from the paper's message-passing rules: responsibilities
``r(i,k) ← s(i,k) − max_{k'≠k} (a(i,k') + s(i,k'))``, availabilities
``a(i,k) ← min(0, r(k,k) + Σ_{i'∉{i,k}} max(0, r(i',k)))`` and
``a(k,k) ← Σ_{i'≠k} max(0, r(i',k))``, both damped; the exemplars are the points with
``a(k,k) + r(k,k) > 0``, and they stop when the exemplar set has not changed for
``convergence_iter`` sweeps. Each point joins the exemplar it is most similar to. Ties are broken
by a tiny deterministic perturbation of the similarities (the paper's advice). The preference
(``s(k,k)``, how readily a point becomes an exemplar) defaults to the median similarity, the
paper's choice for a moderate number of clusters.
"""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError

__all__ = ["affinity_propagation"]


def affinity_propagation(
    similarity: np.ndarray,
    preference: float | None = None,
    damping: float = 0.5,
    max_iter: int = 400,
    convergence_iter: int = 20,
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster n points given their (n, n) similarities (higher = more alike).

    Returns:
        (exemplars, labels): (C,) int indices of the exemplar points, ascending, and (n,) int
        index into ``exemplars`` of each point's cluster. When the messages never settle on an
        exemplar, the point with the largest total similarity is the single exemplar.
    """
    s = np.array(similarity, dtype=np.float64)
    n = len(s)
    if s.ndim != 2 or s.shape != (n, n) or n == 0 or not np.all(np.isfinite(s)):
        raise ConfigError(f"similarity must be a finite non-empty (n, n) array; got {s.shape}")
    if not 0.5 <= damping < 1.0:
        raise ConfigError(f"damping must be in [0.5, 1); got {damping}")
    if n == 1:
        return np.array([0]), np.array([0])
    off = ~np.eye(n, dtype=bool)
    pref = float(np.median(s[off])) if preference is None else float(preference)
    s[np.diag_indices(n)] = pref
    scale = np.ptp(s) or 1.0
    s += 1e-9 * scale * np.random.default_rng(0).standard_normal((n, n))
    r = np.zeros((n, n))
    a = np.zeros((n, n))
    rows = np.arange(n)
    last, stable = None, 0
    for _ in range(max_iter):  # sweeps of message passing
        t = a + s
        first = np.argmax(t, axis=1)
        best = t[rows, first]
        t[rows, first] = -np.inf
        second = t.max(axis=1)
        r_new = s - best[:, None]
        r_new[rows, first] = s[rows, first] - second
        r = damping * r + (1.0 - damping) * r_new
        rp = np.maximum(r, 0.0)
        rp[rows, rows] = r[rows, rows]
        col = rp.sum(axis=0)
        a_new = np.minimum(col[None, :] - rp, 0.0)
        a_new[rows, rows] = col - r[rows, rows]
        a = damping * a + (1.0 - damping) * a_new
        ex = np.flatnonzero(np.diag(a) + np.diag(r) > 0)
        if last is not None and np.array_equal(ex, last):
            stable += 1
            if stable >= convergence_iter and len(ex):
                break
        else:
            stable = 0
        last = ex
    s[np.diag_indices(n)] = np.inf  # an exemplar belongs to itself
    if len(last) == 0:
        sim = np.array(similarity, dtype=np.float64)
        last = np.array([int(np.argmax(sim.sum(axis=1)))])
    labels = np.argmax(s[:, last], axis=1)
    return last, labels
