"""Waypoint trajectories between the world, a camera frame and the original DDG view frame.

The DDG view frame (DESIGN.md §6) has rows ``right = gaze × ẑ`` (normalised), ``up = right ×
gaze``, ``gaze`` and origin at the camera centre ``c``; its matrix ``V`` has det −1, a
reflection, so a hand orientation ``R`` (a rotation) seen from it is ``M = V R`` with det −1,
which no quaternion can represent. We store the quaternion of ``−M`` (det +1): the point
reflection ``−I`` composed with ``M``. Positions are plain view coordinates, ``p_v = V (p − c)``.
Inverse: ``R = −Vᵀ R(q_v)``, ``p = Vᵀ p_v + c``. Both maps are exact inverses (to rounding).
"""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError
from ddg.geometry import matrix_to_quat, quat_to_matrix

__all__ = ["ddg_view_matrix", "from_ddg_view", "to_ddg_view", "to_frame"]


def _check(traj: np.ndarray) -> np.ndarray:
    traj = np.asarray(traj, dtype=np.float64)
    if traj.ndim != 3 or traj.shape[2] < 8:
        raise ConfigError(f"trajectories must be (N, T, 7 + D); got shape {traj.shape}")
    return traj


def to_frame(traj_world: np.ndarray, T_frame_world: np.ndarray) -> np.ndarray:
    """(N, T, 7+D) world waypoints → the same in a proper frame; ``T_frame_world`` (N, 4, 4)."""
    traj = _check(traj_world)
    T = np.asarray(T_frame_world, dtype=np.float64)
    if T.shape != (len(traj), 4, 4):
        raise ConfigError(f"T_frame_world must be ({len(traj)}, 4, 4); got {T.shape}")
    out = traj.copy()
    R = T[:, None, :3, :3]
    out[..., :3] = (
        np.einsum("ntij,ntj->nti", np.broadcast_to(R, traj.shape[:2] + (3, 3)), traj[..., :3])
        + T[:, None, :3, 3]
    )
    out[..., 3:7] = matrix_to_quat(R @ quat_to_matrix(traj[..., 3:7]))
    return out


def ddg_view_matrix(gaze: np.ndarray) -> np.ndarray:
    """(N, 3) gaze directions → (N, 3, 3) view matrices with rows right, up, gaze (det −1)."""
    g = np.asarray(gaze, dtype=np.float64).reshape(-1, 3)
    g = g / np.linalg.norm(g, axis=1, keepdims=True)
    right = np.cross(g, [0.0, 0.0, 1.0])
    n = np.linalg.norm(right, axis=1, keepdims=True)
    if np.any(n < 1e-9):
        raise ConfigError("a DDG view frame needs a gaze that is not vertical (gaze × z = 0)")
    right = right / n
    up = np.cross(right, g)
    return np.stack([right, up, g], axis=1)


def to_ddg_view(traj_world: np.ndarray, gaze: np.ndarray, cam_pos: np.ndarray) -> np.ndarray:
    """(N, T, 7+D) world waypoints → DDG view frame; gaze, cam_pos (N, 3) in the world, m."""
    traj = _check(traj_world)
    V = ddg_view_matrix(gaze)[:, None]
    c = np.asarray(cam_pos, dtype=np.float64).reshape(-1, 1, 3)
    out = traj.copy()
    out[..., :3] = np.einsum(
        "ntij,ntj->nti", np.broadcast_to(V, traj.shape[:2] + (3, 3)), traj[..., :3] - c
    )
    out[..., 3:7] = matrix_to_quat(-(V @ quat_to_matrix(traj[..., 3:7])))
    return out


def from_ddg_view(traj_view: np.ndarray, gaze: np.ndarray, cam_pos: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_ddg_view`: (N, T, 7+D) DDG view waypoints → world."""
    traj = _check(traj_view)
    Vt = np.swapaxes(ddg_view_matrix(gaze), 1, 2)[:, None]
    c = np.asarray(cam_pos, dtype=np.float64).reshape(-1, 1, 3)
    out = traj.copy()
    out[..., :3] = (
        np.einsum("ntij,ntj->nti", np.broadcast_to(Vt, traj.shape[:2] + (3, 3)), traj[..., :3]) + c
    )
    out[..., 3:7] = matrix_to_quat(-(Vt @ quat_to_matrix(traj[..., 3:7])))
    return out
