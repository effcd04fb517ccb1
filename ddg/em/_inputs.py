"""The EM's inputs: waypoints in the camera frame, the flat grasp vector, the image tensor."""

from __future__ import annotations

import numpy as np
import torch

from ddg.errors import ConfigError
from ddg.geometry import invert, matrix_to_quat, quat_canonical, quat_multiply, quat_normalize

__all__ = [
    "grasp_vector",
    "image_tensor",
    "split_grasp_vector",
    "to_camera_frame",
    "to_world_frame",
]


def _check_T(T: np.ndarray, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ConfigError(f"{name} must be a finite (4, 4) rigid transform; got shape {T.shape}")
    return T


def _transform_waypoints(w: np.ndarray, T_new_old: np.ndarray) -> np.ndarray:
    w = np.asarray(w, dtype=np.float64)
    if w.ndim < 1 or w.shape[-1] < 8:
        raise ConfigError(
            f"waypoints have shape {w.shape}; expected (..., 7+D) = [px, py, pz, qw, qx, qy, qz, "
            "joints...]"
        )
    R, t = T_new_old[:3, :3], T_new_old[:3, 3]
    out = w.copy()
    out[..., :3] = w[..., :3] @ R.T + t
    q_R = matrix_to_quat(R)
    out[..., 3:7] = quat_canonical(  # w ≥ 0, as the store writes traj_cam (ddg.data._frames)
        quat_normalize(quat_multiply(np.broadcast_to(q_R, w[..., 3:7].shape), w[..., 3:7]))
    )
    return out


def to_camera_frame(waypoints_world: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Waypoints (M, W, 7+D) in the world frame → the same in the camera (OpenCV) frame.

    Positions in metres map through ``T_cam_world = inverse(T_world_cam)``; wxyz quaternions are
    left-multiplied by its rotation; joints are unchanged. Any leading shape is accepted.
    """
    T = _check_T(T_world_cam, "T_world_cam")
    return _transform_waypoints(waypoints_world, invert(T))


def to_world_frame(waypoints_cam: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_camera_frame`: camera-frame waypoints (..., 7+D) → world frame."""
    return _transform_waypoints(waypoints_cam, _check_T(T_world_cam, "T_world_cam"))


def grasp_vector(
    waypoints_cam: np.ndarray, grasp_type: np.ndarray | int, n_types: int = 10
) -> np.ndarray:
    """The EM's grasp input: flattened waypoints plus the grasp-type one-hot.

    Args:
        waypoints_cam: (M, W, 7+D) or (W, 7+D) camera-frame waypoints (m, wxyz, rad).
        grasp_type: (M,) int type indices in [0, n_types), a scalar, or (M, n_types) one-hots.
        n_types: length of the one-hot (10 in the paper).

    Returns:
        (M, W·(7+D) + n_types) float32 — (M, 280) for 10 waypoints of the 27-number hand.
    """
    w = np.asarray(waypoints_cam, dtype=np.float64)
    if w.ndim == 2:
        w = w[None]
    if w.ndim != 3 or w.shape[-1] < 8:
        raise ConfigError(f"waypoints_cam has shape {w.shape}; expected (M, W, 7+D) or (W, 7+D)")
    m = w.shape[0]
    t = np.asarray(grasp_type)
    if t.ndim == 2:
        if t.shape != (m, n_types):
            raise ConfigError(
                f"grasp-type one-hots have shape {t.shape}; expected ({m}, {n_types})"
            )
        onehot = t.astype(np.float64)
    else:
        t = np.broadcast_to(t.astype(np.int64), (m,))
        if t.size and (t.min() < 0 or t.max() >= n_types):
            raise ConfigError(f"grasp types must be in [0, {n_types}); got {t.min()}..{t.max()}")
        onehot = np.eye(n_types)[t]
    return np.concatenate([w.reshape(m, -1), onehot], axis=1).astype(np.float32)


def split_grasp_vector(
    g: np.ndarray, n_waypoints: int = 10, n_types: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`grasp_vector`: (M, G) → waypoints (M, W, 7+D) and type indices (M,)."""
    g = np.asarray(g)
    if g.ndim == 1:
        g = g[None]
    k = g.shape[1] - n_types
    if k <= 0 or k % n_waypoints:
        raise ConfigError(
            f"grasp vectors of length {g.shape[1]} do not hold {n_waypoints} waypoints"
        )
    return g[:, :k].reshape(len(g), n_waypoints, -1), np.argmax(g[:, k:], axis=1)


def image_tensor(image) -> torch.Tensor:
    """EM image(s) (224, 224, 3) / (B, 224, 224, 3) HWC or (3, H, W) / (B, 3, H, W) CHW →
    (B, 3, H, W) float32 tensor. Channels-last is recognised by a last axis of length 3."""
    x = torch.as_tensor(np.asarray(image) if not torch.is_tensor(image) else image)
    if x.ndim == 3:
        x = x[None]
    if x.ndim != 4:
        raise ConfigError(
            f"EM image has shape {tuple(x.shape)}; expected (224, 224, 3) or (B, 3, H, W)"
        )
    if x.shape[-1] == 3 and x.shape[1] != 3:
        x = x.permute(0, 3, 1, 2)
    if x.shape[1] != 3 or x.shape[2] < 32 or x.shape[3] < 32:
        raise ConfigError(f"EM image has shape {tuple(x.shape)}; expected 3 channels, >= 32 px")
    return x.to(torch.float32).contiguous()
