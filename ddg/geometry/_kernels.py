"""Kernel densities on R^n and on unit quaternions, their sampler, and KDE evaluation, batched.

The grasp model's kernel (paper eq. 2, without the curvature factor) is a product of an isotropic
Gaussian on positions and a pair of antipodal von Mises–Fisher densities on unit quaternions:

    K(p, q | mu_p, mu_q) = N_3(p | mu_p, sigma_p) · Θ(q | mu_q, kappa_q),
    Θ(q | mu, κ) = ½ vMF(q | mu, κ) + ½ vMF(q | −mu, κ) = C_4(κ) cosh(κ mu·q),
    C_4(κ) = κ / (4π² I_1(κ)).

Θ is a density on S³ with respect to the uniform surface measure (total area 2π²); it is
invariant under q → −q, so as a density on SO(3) (volume π² under the same measure) it is 2Θ.
Every function returns log densities and broadcasts its leading batch dimensions.
"""

from __future__ import annotations

import numpy as np
from scipy.special import gammaln, ive, logsumexp

from ddg.errors import ConfigError
from ddg.geometry._poses import as_generator

__all__ = [
    "antipodal_vmf_logpdf",
    "gaussian_logpdf",
    "kde_logpdf",
    "sample_antipodal_vmf",
    "sample_vmf",
    "se3_kernel_logpdf",
    "vmf_logpdf",
]

_UNIT_TOL = 1e-6
_LOG_2PI = float(np.log(2.0 * np.pi))


def _as_last(a, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0 or (n is not None and a.shape[-1] != n):
        want = f"(..., {n})" if n is not None else "(..., n)"
        raise ConfigError(f"{name} must have shape {want}; got {a.shape}")
    return a


def _as_unit(a, name: str, n: int | None = None) -> np.ndarray:
    a = _as_last(a, name, n)
    norm = np.linalg.norm(a, axis=-1)
    if not np.all(np.abs(norm - 1.0) < _UNIT_TOL):
        worst = float(norm.flat[np.argmax(np.abs(norm - 1.0))])
        raise ConfigError(f"{name} must be unit vectors along the last axis; found norm {worst}")
    return a


def _as_kappa(kappa) -> np.ndarray:
    kappa = np.asarray(kappa, dtype=np.float64)
    if not np.all(np.isfinite(kappa) & (kappa >= 0.0)):
        raise ConfigError(f"kappa must be finite and >= 0; got {kappa}")
    return kappa


def _as_sigma(sigma) -> np.ndarray:
    sigma = np.asarray(sigma, dtype=np.float64)
    if not np.all(np.isfinite(sigma) & (sigma > 0.0)):
        raise ConfigError(f"sigma must be finite and > 0; got {sigma}")
    return sigma


def _log_ive(nu: float, k: np.ndarray) -> np.ndarray:
    """log(I_ν(κ) e^{−κ}) for κ > 0; Hankel's expansion where scipy's ive turns NaN (κ ≳ 1e10)."""
    big = k > 1e6
    small = np.log(ive(nu, np.where(big, 1.0, k)))
    kb = np.where(big, k, 1e6)
    m = 4.0 * nu * nu
    # Three terms: relative error O(κ^-3) < 1e-18 for κ > 1e6.
    series = (-(m - 1.0) + 0.5 * (m - 1.0) * (m - 9.0) / (8.0 * kb)) / (8.0 * kb)
    return np.where(big, -0.5 * np.log(2.0 * np.pi * kb) + np.log1p(series), small)


def _log_vmf_norm_scaled(kappa: np.ndarray, p: int) -> np.ndarray:
    """log(C_p(κ) e^κ), C_p(κ) = κ^{p/2−1} / ((2π)^{p/2} I_{p/2−1}(κ)) (w.r.t. surface measure).

    Folding e^κ in lets callers add κ(t − 1) ≤ 0 instead of cancelling −κ against κt.
    """
    nu = 0.5 * p - 1.0
    # κ → 0 limit: 1 / area(S^{p−1}), area = 2 π^{p/2} / Γ(p/2).
    log_uniform = float(gammaln(0.5 * p) - np.log(2.0) - 0.5 * p * np.log(np.pi))
    tiny = kappa < 1e-12
    k = np.where(tiny, 1.0, kappa)
    out = nu * np.log(k) - 0.5 * p * _LOG_2PI - _log_ive(nu, k)
    return np.where(tiny, log_uniform, out)


def gaussian_logpdf(x, mu, sigma) -> np.ndarray:
    """Log density of the isotropic n-variate Gaussian N_n(x | mu, sigma² I).

    Args:
        x: (..., n) points, in any unit (metres for positions).
        mu: (..., n) means, broadcastable against ``x``, same unit.
        sigma: scalar or (...,) standard deviation > 0, same unit, broadcastable against the
            batch shape of ``x`` and ``mu``.

    Returns:
        (...,) float64 log density, normalised w.r.t. Lebesgue measure (log of 1/unit^n).
    """
    x = _as_last(x, "x")
    mu = _as_last(mu, "mu", x.shape[-1])
    sigma = _as_sigma(sigma)
    n = x.shape[-1]
    d2 = np.sum((x - mu) ** 2, axis=-1)
    return -0.5 * d2 / sigma**2 - n * np.log(sigma) - 0.5 * n * _LOG_2PI


def vmf_logpdf(x, mu, kappa) -> np.ndarray:
    """Log density of the von Mises–Fisher distribution on S^{p−1}, C_p(κ) exp(κ mu·x).

    Args:
        x: (..., p) unit vectors.
        mu: (..., p) unit mean directions, broadcastable against ``x``.
        kappa: scalar or (...,) concentration ≥ 0 (dimensionless; κ = 0 is uniform).

    Returns:
        (...,) float64 log density w.r.t. the uniform surface measure on S^{p−1}.
    """
    x = _as_unit(x, "x")
    p = x.shape[-1]
    mu = _as_unit(mu, "mu", p)
    kappa = _as_kappa(kappa)
    t = np.clip(np.sum(x * mu, axis=-1), -1.0, 1.0)
    return _log_vmf_norm_scaled(kappa, p) + kappa * (t - 1.0)


def antipodal_vmf_logpdf(q, mu, kappa) -> np.ndarray:
    """Log of Θ(q | mu, κ) = ½ vMF(q | mu, κ) + ½ vMF(q | −mu, κ) on unit quaternions (S³).

    Θ = κ cosh(κ mu·q) / (4π² I_1(κ)); it is the same for q and −q and for mu and −mu, and
    stays accurate for κ from 0 up to 1e300 (works with I_1(κ) e^{−κ} and log cosh(κt) − κ).

    Args:
        q: (..., 4) unit wxyz quaternions.
        mu: (..., 4) unit wxyz kernel centres, broadcastable against ``q``
            (e.g. q (N, 1, 4) with mu (1, K, 4) gives (N, K)).
        kappa: scalar or (...,) concentration ≥ 0 (dimensionless; κ = 0 is uniform, 1/(2π²)).

    Returns:
        (...,) float64 log density w.r.t. the uniform surface measure on S³ (area 2π²).
    """
    q = _as_unit(q, "q", 4)
    mu = _as_unit(mu, "mu", 4)
    kappa = _as_kappa(kappa)
    t = np.minimum(np.abs(np.sum(q * mu, axis=-1)), 1.0)
    # log cosh(κt) − κ = κ(t − 1) + log1p(e^{−2κt}) − log 2 for t ≥ 0: no overflow, no cancellation.
    log_cosh_m_k = kappa * (t - 1.0) + np.log1p(np.exp(-2.0 * kappa * t)) - np.log(2.0)
    return _log_vmf_norm_scaled(kappa, 4) + log_cosh_m_k


def se3_kernel_logpdf(p, q, mu_p, mu_q, sigma_p, kappa_q) -> np.ndarray:
    """Log of the pose kernel N_3(p | mu_p, sigma_p) · Θ(q | mu_q, kappa_q) (paper eq. 2, no r).

    Args:
        p: (..., 3) positions in metres.
        q: (..., 4) unit wxyz quaternions.
        mu_p: (..., 3) kernel centre positions in metres, broadcastable against ``p``.
        mu_q: (..., 4) kernel centre quaternions, broadcastable against ``q``.
        sigma_p: scalar or (...,) position bandwidth in metres.
        kappa_q: scalar or (...,) orientation concentration (dimensionless).

    Returns:
        (...,) float64 log density w.r.t. Lebesgue measure on R³ (1/m³) times the uniform
        surface measure on S³.
    """
    p = _as_last(p, "p", 3)
    mu_p = _as_last(mu_p, "mu_p", 3)
    return gaussian_logpdf(p, mu_p, sigma_p) + antipodal_vmf_logpdf(q, mu_q, kappa_q)


def kde_logpdf(logk, log_weights=None, axis: int = -1, normalize: bool = True) -> np.ndarray:
    """Log of a kernel density estimate, log Σ_j w_j K_j, from per-kernel log densities.

    Args:
        logk: (..., K, ...) log kernel densities; the kernels run along ``axis``.
        log_weights: log weights broadcastable against ``logk`` (−inf for a zero weight), or None
            for equal weights 1/K.
        axis: the kernel axis of ``logk``.
        normalize: rescale the weights to sum to one along ``axis`` (the paper's convention).

    Returns:
        ``logk`` reduced over ``axis``, float64; −inf where every weighted kernel is zero.
    """
    logk = np.asarray(logk, dtype=np.float64)
    if logk.ndim == 0:
        raise ConfigError("logk must have a kernel axis; got a scalar")
    k = logk.shape[axis]
    if k == 0:
        raise ConfigError(f"logk has no kernels along axis {axis}; shape {logk.shape}")
    if log_weights is None:
        return logsumexp(logk, axis=axis) - np.log(k)
    lw = np.broadcast_to(np.asarray(log_weights, dtype=np.float64), logk.shape)
    if np.any(np.isnan(lw)) or np.any(lw == np.inf):
        raise ConfigError("log_weights must be finite or -inf")
    out = logsumexp(logk + lw, axis=axis)
    if normalize:
        total = logsumexp(lw, axis=axis)
        # All-zero weights leave out = −inf; avoid −inf − (−inf).
        out = out - np.where(np.isneginf(total), 0.0, total)
    return out


def _wood_cosines(g: np.random.Generator, kappa: np.ndarray, p: int) -> np.ndarray:
    """Draw 1 − t, t = mu·x, for vMF samples on S^{p−1} by Wood's (1994) rejection, flat arrays.

    Works with s = 1 − t throughout so that t close to 1 (large κ) keeps its precision.
    """
    m = p - 1.0
    # b = (−2κ + √(4κ² + m²)) / m, written without cancellation.
    b = m / (2.0 * kappa + np.hypot(2.0 * kappa, m))
    d0 = 2.0 * b / (1.0 + b)  # 1 − x0
    log_1mx0sq = np.log(d0) + np.log(2.0 - d0)
    s = np.empty_like(kappa)
    todo = np.arange(kappa.size)
    while todo.size:
        bt, d0t, kt = b[todo], d0[todo], kappa[todo]
        z = g.beta(0.5 * m, 0.5 * m, size=todo.size)
        u = g.random(todo.size)
        st = 2.0 * bt * z / (1.0 - (1.0 - bt) * z)  # 1 − W
        # Accept when κ(W − x0) + m log(1 − x0 W) − m log(1 − x0²) ≥ log U.
        crit = kt * (d0t - st) + m * (np.log(st + d0t - d0t * st) - log_1mx0sq[todo])
        ok = crit >= np.log(u)
        s[todo[ok]] = st[ok]
        todo = todo[~ok]
    return s


def sample_vmf(rng, mu, kappa, n: int | None = None) -> np.ndarray:
    """Draw von Mises–Fisher samples on S^{p−1}, p ≥ 2, by Wood's (1994) rejection algorithm.

    Rejection is vectorised: each round re-draws only the rejected entries. Stable for κ = 0
    (uniform) and for large κ (1e4 and beyond).

    Args:
        rng: ``numpy.random.Generator`` or seed.
        mu: (..., p) unit mean directions.
        kappa: scalar or (...,) concentration ≥ 0, broadcastable against ``mu``'s batch shape.
        n: number of samples per (mu, kappa); None for one sample without a sample axis.

    Returns:
        (*batch, p) float64 unit vectors for ``n=None``, else (n, *batch, p); ``batch`` is the
        broadcast of ``mu.shape[:-1]`` and ``kappa.shape``.
    """
    g = as_generator(rng)
    mu = _as_unit(mu, "mu")
    p = mu.shape[-1]
    if p < 2:
        raise ConfigError(f"mu must have at least 2 components (S^1 or higher); got p = {p}")
    kappa = _as_kappa(kappa)
    if n is not None and (not isinstance(n, int | np.integer) or n < 0):
        raise ConfigError(f"n must be a non-negative int or None; got {n!r}")
    batch = np.broadcast_shapes(mu.shape[:-1], kappa.shape)
    shape = batch if n is None else (int(n),) + batch
    mu = np.broadcast_to(mu / np.linalg.norm(mu, axis=-1, keepdims=True), shape + (p,))
    kappa = np.broadcast_to(kappa, shape)
    s = _wood_cosines(g, kappa.ravel().copy(), p).reshape(shape)[..., None]
    # A Gaussian projected orthogonal to mu is uniform on the great sphere orthogonal to mu.
    v = g.standard_normal(shape + (p,))
    v -= np.sum(v * mu, axis=-1, keepdims=True) * mu
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    x = (1.0 - s) * mu + np.sqrt(s * (2.0 - s)) * v
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def sample_antipodal_vmf(rng, mu, kappa, n: int | None = None, canonical: bool = False):
    """Draw unit quaternions from Θ(q | mu, κ) = ½ vMF(mu, κ) + ½ vMF(−mu, κ) on S³.

    Each vMF sample gets an independent fair sign, so the result is a true draw from the
    antipodal pair (half lie near −mu). Both signs are the same rotation.

    Args:
        rng: ``numpy.random.Generator`` or seed.
        mu: (..., 4) unit wxyz kernel centres.
        kappa: scalar or (...,) concentration ≥ 0.
        n: number of samples per (mu, kappa); None for one sample without a sample axis.
        canonical: return the representative with w ≥ 0 instead of the random sign.

    Returns:
        (*batch, 4) float64 unit quaternions for ``n=None``, else (n, *batch, 4).
    """
    g = as_generator(rng)
    _as_last(mu, "mu", 4)
    x = sample_vmf(g, mu, kappa, n)
    if canonical:
        return np.where(x[..., :1] < 0.0, -x, x)
    sign = np.where(g.random(x.shape[:-1] + (1,)) < 0.5, -1.0, 1.0)
    return sign * x
