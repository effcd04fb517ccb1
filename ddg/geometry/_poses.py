"""Rigid transforms: unit quaternions (w, x, y, z) and 4×4 homogeneous matrices, batched.

Conventions (DESIGN.md §2): quaternions are scalar-first ``q_wxyz``; a transform is named by its
frames, ``T_a_b`` maps coordinates in frame ``b`` to frame ``a`` so ``T_a_c = T_a_b @ T_b_c``.
Every function accepts leading batch dimensions and broadcasts them; nothing loops in Python.
q and −q are the same rotation; :func:`quat_canonical` picks the one with w ≥ 0.
"""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError

__all__ = [
    "as_generator",
    "invert",
    "matrix_to_pose",
    "matrix_to_quat",
    "pose_to_matrix",
    "quat_angle",
    "quat_canonical",
    "quat_conjugate",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
    "random_quaternions",
    "transform_points",
]


def as_generator(rng: np.random.Generator | int | None) -> np.random.Generator:
    """Return ``rng`` itself when it is a Generator, else a new PCG64 Generator seeded with it."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def _check_last(a: np.ndarray, n: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape[-1:] != (n,):
        raise ConfigError(f"{name} must have shape (..., {n}); got {a.shape}")
    return a


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """(..., 4) → unit quaternions; a zero quaternion is an error."""
    q = _check_last(q, 4, "quaternion")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ConfigError("quaternion of zero norm cannot be normalised")
    return q / n


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions with w ≥ 0 (the representative of ±q)."""
    q = _check_last(q, 4, "quaternion")
    return np.where(q[..., :1] < 0, -q, q)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """(..., 4) inverse rotation of unit quaternions."""
    q = _check_last(q, 4, "quaternion")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 of (..., 4) wxyz quaternions (rotate by q2, then q1)."""
    q1 = _check_last(q1, 4, "q1")
    q2 = _check_last(q2, 4, "q2")
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions."""
    q = _check_last(q, 4, "quaternion")
    v = _check_last(v, 3, "vector")
    u = q[..., 1:]
    w = q[..., :1]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit wxyz quaternions → (..., 3, 3) rotation matrices."""
    q = quat_normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return r.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices → (..., 4) canonical (w ≥ 0) wxyz quaternions."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ConfigError(f"rotation matrices must have shape (..., 3, 3); got {R.shape}")
    m = R.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    # Shepperd: build q from the largest of 4w², 4x², 4y², 4z² (well conditioned), batched.
    t = np.stack([m00 + m11 + m22, m00 - m11 - m22, m11 - m00 - m22, m22 - m00 - m11], axis=1)
    k = np.argmax(t, axis=1)
    s = np.sqrt(np.maximum(1.0 + t[np.arange(len(m)), k], 1e-300))
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s21, s02, s10 = m[:, 2, 1] + m[:, 1, 2], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 0] + m[:, 0, 1]
    cand = np.stack(
        [
            np.stack([s * s, d21, d02, d10], axis=1),
            np.stack([d21, s * s, s10, s02], axis=1),
            np.stack([d02, s10, s * s, s21], axis=1),
            np.stack([d10, s02, s21, s * s], axis=1),
        ],
        axis=1,
    )
    q = cand[np.arange(len(m)), k] / (2.0 * s[:, None])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return quat_canonical(q.reshape(R.shape[:-2] + (4,)))


def pose_to_matrix(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """Position (..., 3) in metres and wxyz quaternion (..., 4) → (..., 4, 4) transform."""
    p = _check_last(p, 3, "position")
    R = quat_to_matrix(q_wxyz)
    batch = np.broadcast_shapes(p.shape[:-1], R.shape[:-2])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 4, 4) transform → (position (..., 3), canonical wxyz quaternion (..., 4))."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise ConfigError(f"transforms must have shape (..., 4, 4); got {T.shape}")
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms: T_b_a from T_a_b."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(T_a_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Map points (..., N, 3) in frame b to frame a with (..., 4, 4) ``T_a_b``."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    p_b = _check_last(p_b, 3, "points")
    return np.einsum("...ij,...nj->...ni", T_a_b[..., :3, :3], p_b) + T_a_b[..., None, :3, 3]


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, in [0, π], between (..., 4) unit quaternions (sign-invariant)."""
    q1 = quat_normalize(q1)
    q2 = quat_normalize(q2)
    q2 = np.where(np.sum(q1 * q2, axis=-1, keepdims=True) < 0, -q2, q2)
    # atan2 of chord lengths keeps full precision near 0 and π, unlike arccos of the dot product.
    return 4.0 * np.arctan2(np.linalg.norm(q1 - q2, axis=-1), np.linalg.norm(q1 + q2, axis=-1))


def quat_slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical interpolation from q0 (t = 0) to q1 (t = 1) along the shorter arc.

    q0, q1: (..., 4) unit quaternions; t: (...,) or scalar in [0, 1]. Returns (..., 4).
    """
    q0 = quat_normalize(q0)
    q1 = quat_normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-8
    safe_s = np.where(near, 1.0, s)
    a = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe_s)
    b = np.where(near, t, np.sin(t * theta) / safe_s)
    return quat_normalize(a * q0 + b * q1)


def random_quaternions(rng: np.random.Generator | int | None, n: int) -> np.ndarray:
    """(n, 4) canonical wxyz quaternions uniform on SO(3) (normalised 4-D Gaussians)."""
    g = as_generator(rng)
    q = g.standard_normal((n, 4))
    return quat_canonical(q / np.linalg.norm(q, axis=-1, keepdims=True))
