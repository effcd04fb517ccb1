"""EM-driven grasp tuning, GA1–3 and SA1–3 with the paper's defaults.

Used by the Tune panel while ``ddg.opt`` has no tuner of its own (this belongs there). The
objective is any batched scorer ``f(W (N, 10, 7+D)) -> (N,)``; GA uses central differences so
it works on any scorer, SA follows the paper's schedule.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ddg.errors import ConfigError
from ddg.hands import fk

METHODS = ("GA1", "GA2", "GA3", "SA1", "SA2", "SA3")


@dataclasses.dataclass
class TuneParams:
    """Paper defaults (section "Grasp optimisation")."""

    ga_iterations: int = 50
    """Gradient-ascent iterations."""
    lr_position: float = 0.001
    """GA learning rate for wrist position, m per unit gradient."""
    lr_joint: float = 0.01
    """GA learning rate for finger joints, rad per unit gradient."""
    sa_iterations: int = 5
    """Simulated-annealing iterations."""
    sa_perturbations: int = 20
    """Random perturbations per SA iteration."""
    sa_temperature: float = 0.2
    """Initial temperature; halved after every iteration."""
    sa_patience: int = 3
    """Stop when the solution has not improved for this many steps."""
    sigma_position: float = 0.001
    """SA1 position move σ, m."""
    sigma_scale: float = 0.001
    """SA2 joint-scale move σ (mean 1)."""
    fd_step: float = 1e-3
    """Finite-difference step for GA on a black-box scorer (m or rad)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if getattr(self, f.name) <= 0:
                raise ConfigError(f"{f.name} must be > 0; got {getattr(self, f.name)}")


def _shift(W: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Move every waypoint of W (..., 10, 7+D) by d (N, 3): (N, 10, 7+D)."""
    out = np.broadcast_to(W, (len(d), *W.shape[-2:])).copy()
    out[..., :3] += d[:, None, :]
    return out


def _scale_final(W: np.ndarray, s: np.ndarray) -> np.ndarray:
    """SA2: scale the last waypoint's joints; the first stays, intermediates interpolate."""
    j0, j1 = W[0, 7:], W[-1, 7:] * s[:, None]
    u = np.linspace(0.0, 1.0, W.shape[0])[None, :, None]
    out = np.broadcast_to(W, (len(s), *W.shape)).copy()
    out[..., 7:] = j0 + u * (j1[:, None, :] - j0)
    return out


def _hits_table(hand, W: np.ndarray) -> np.ndarray:
    """(N,) whether any link origin of any waypoint is below the table top (z = 0)."""
    T = fk(hand, W)
    return (T[..., 2, 3] < 0.0).reshape(len(W), -1).any(axis=1)


def tune(method: str, W0: np.ndarray, objective, hand, params: TuneParams | None = None, seed=0):
    """Iterates ``[(W (10, 7+D), score)]`` starting at ``W0`` (iterate 0)."""
    if method not in METHODS:
        raise ConfigError(f"unknown tuning method {method!r}; known: {', '.join(METHODS)}")
    p = params or TuneParams()
    W = np.asarray(W0, np.float64)
    s = float(objective(W[None])[0])
    its = [(W, s)]
    if method.startswith("GA"):
        pos, joints = method in ("GA1", "GA3"), method in ("GA2", "GA3")
        for _ in range(p.ga_iterations):
            W = W.copy()
            h = p.fd_step
            if pos:
                e = np.eye(3) * h
                f = objective(np.concatenate([_shift(W[None], e), _shift(W[None], -e)]))
                W[:, :3] += p.lr_position * (f[:3] - f[3:]) / (2 * h)
            if joints:
                nj = W.shape[0] * (W.shape[1] - 7)
                E = np.zeros((nj, *W.shape))
                E.reshape(nj, -1)[np.arange(nj), _joint_flat_index(W.shape)] = h
                f = objective(np.concatenate([W + E, W - E]))
                g = ((f[:nj] - f[nj:]) / (2 * h)).reshape(W.shape[0], -1)
                W[:, 7:] += p.lr_joint * g
            its.append((W, float(objective(W[None])[0])))
        return its
    rng = np.random.default_rng(seed)
    T, stale = p.sa_temperature, 0
    for _ in range(p.sa_iterations):
        n = p.sa_perturbations
        C = np.broadcast_to(W, (n, *W.shape)).copy()
        if method in ("SA2", "SA3"):
            C = _scale_final(W, rng.normal(1.0, p.sigma_scale, n))
        if method in ("SA1", "SA3"):
            C = _shift(C, rng.normal(0.0, p.sigma_position, (n, 3)))
        ok = ~_hits_table(hand, C)
        if ok.any():
            C = C[ok]
            f = objective(C)
            b = int(np.argmax(f))
            if f[b] > s or rng.uniform() < np.exp((f[b] - s) / T):
                stale = 0 if f[b] > s else stale + 1
                W, s = C[b], float(f[b])
            else:
                stale += 1
        else:
            stale += 1
        its.append((W, s))
        T *= 0.5
        if stale >= p.sa_patience:
            break
    return its


def _joint_flat_index(shape) -> np.ndarray:
    w, d = shape
    return (np.arange(w)[:, None] * d + 7 + np.arange(d - 7)[None, :]).ravel()
