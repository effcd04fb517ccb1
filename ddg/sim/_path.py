"""Waypoint trajectories: validation-free interpolation along the path, timing and lift profile.

A waypoint is ``[px, py, pz, qw, qx, qy, qz, j_0 … j_{D-1}]`` (DESIGN.md §2): the wrist pose in the
world and the joint angles. Between waypoints the position and joints move linearly and the
orientation by slerp; the path parameter ``s ∈ [0, 1]`` is the fraction of the path's length,
where a radian of wrist rotation counts as ``rotation_length`` metres.
"""

from __future__ import annotations

import numpy as np

from ddg.geometry import quat_angle, quat_normalize, quat_slerp

__all__ = [
    "dense_path_parameters",
    "interpolate_path",
    "min_jerk",
    "segment_lengths",
]


def segment_lengths(waypoints: np.ndarray, rotation_length: float) -> np.ndarray:
    """(W-1,) lengths of the path's segments, m (translation + rotation_length · angle)."""
    w = np.asarray(waypoints, dtype=np.float64)
    if len(w) < 2:
        return np.zeros(0)
    dp = np.linalg.norm(np.diff(w[:, :3], axis=0), axis=1)
    da = quat_angle(w[:-1, 3:7], w[1:, 3:7])
    return dp + rotation_length * da


def _knots(waypoints: np.ndarray, rotation_length: float) -> np.ndarray:
    """(W,) path parameter at each waypoint; a zero-length path puts its knots evenly."""
    lengths = segment_lengths(waypoints, rotation_length)
    if len(lengths) == 0:
        return np.zeros(1)
    total = lengths.sum()
    if total <= 1e-12:
        return np.linspace(0.0, 1.0, len(waypoints))
    return np.concatenate([[0.0], np.cumsum(lengths) / total])


def interpolate_path(
    waypoints: np.ndarray, s: np.ndarray, rotation_length: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses along the path at parameters ``s`` (N,) in [0, 1].

    waypoints: (W, 7+D). Returns positions (N, 3) m, quaternions (N, 4) wxyz, joints (N, D) rad.
    """
    w = np.asarray(waypoints, dtype=np.float64)
    s = np.clip(np.atleast_1d(np.asarray(s, dtype=np.float64)), 0.0, 1.0)
    if len(w) == 1:
        n = len(s)
        return (
            np.repeat(w[:, :3], n, 0),
            np.repeat(quat_normalize(w[:, 3:7]), n, 0),
            np.repeat(w[:, 7:], n, 0),
        )
    knots = _knots(w, rotation_length)
    seg = np.clip(np.searchsorted(knots, s, side="right") - 1, 0, len(w) - 2)
    span = knots[seg + 1] - knots[seg]
    t = np.where(span > 0, (s - knots[seg]) / np.where(span > 0, span, 1.0), 1.0)
    a, b = w[seg], w[seg + 1]
    pos = a[:, :3] + t[:, None] * (b[:, :3] - a[:, :3])
    quat = quat_slerp(a[:, 3:7], b[:, 3:7], t)
    joints = a[:, 7:] + t[:, None] * (b[:, 7:] - a[:, 7:])
    return pos, quat, joints


def dense_path_parameters(
    waypoints: np.ndarray,
    spacing: float,
    angle: float,
    joint_step: float,
    rotation_length: float = 0.1,
) -> np.ndarray:
    """Path parameters (M,) dense enough that consecutive poses differ by at most ``spacing`` m,
    ``angle`` rad of wrist rotation and ``joint_step`` rad in any joint; includes every waypoint.
    """
    w = np.asarray(waypoints, dtype=np.float64)
    if len(w) == 1:
        return np.zeros(1)
    knots = _knots(w, rotation_length)
    dp = np.linalg.norm(np.diff(w[:, :3], axis=0), axis=1)
    da = quat_angle(w[:-1, 3:7], w[1:, 3:7])
    dj = np.abs(np.diff(w[:, 7:], axis=0)).max(axis=1, initial=0.0)
    counts = np.maximum.reduce(
        [np.ceil(dp / spacing), np.ceil(da / angle), np.ceil(dj / joint_step), np.ones(len(dp))]
    ).astype(int)
    parts = [knots[i] + (knots[i + 1] - knots[i]) * np.arange(c) / c for i, c in enumerate(counts)]
    return np.concatenate([*parts, [1.0]])


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10u³ − 15u⁴ + 6u⁵ on u ∈ [0, 1] (zero velocity and acceleration at
    both ends, so a lift starts and stops without a jolt)."""
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))
