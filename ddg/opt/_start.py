"""Shared checks of the tuners' inputs: the start trajectory and the joint limits."""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError, HandError

__all__ = ["check_start", "joint_limits"]


def check_start(waypoints_cam: np.ndarray) -> np.ndarray:
    """(W, 7+D) finite float64 copy of a start trajectory."""
    w = np.array(waypoints_cam, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] < 8 or not np.all(np.isfinite(w)):
        raise ConfigError(
            f"start waypoints have shape {w.shape}; expected a finite (W >= 2, 7+D) trajectory"
        )
    return w


def joint_limits(hand, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower (D,), upper (D,)) rad from a ``Hand`` or a (lower, upper) pair."""
    lo, hi = (hand.lower, hand.upper) if hasattr(hand, "lower") else hand
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if lo.shape != (n_joints,) or hi.shape != (n_joints,) or np.any(lo > hi):
        raise HandError(
            f"joint limits have shapes {lo.shape}, {hi.shape}; the waypoints hold {n_joints} "
            "joints (lower <= upper expected)"
        )
    return lo, hi
