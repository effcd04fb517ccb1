"""Wrist poses from world directions, hand-frame grip points, and the demonstrated approach.

The dlr2 wrist frame (``Hand.palm_normal`` x, ``thumb_direction`` y, ``finger_direction`` z):
a grasp's orientation is fixed by saying where the palm normal and the fingers point in the
world; its position by putting a hand-frame grip point (e.g. between the thumb and forefinger
tips) on a target point of the object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import ConfigError
from ddg.geometry import matrix_to_quat
from ddg.hands import fk

if TYPE_CHECKING:
    from ddg.hands import Hand

__all__ = [
    "approach_waypoints",
    "link_point",
    "rotation_from_axes",
    "unit",
    "wrist_position",
]


def unit(v) -> np.ndarray:
    """(3,) v / |v|; a zero vector is a ConfigError."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ConfigError(f"cannot normalise a zero vector {v}")
    return v / n


def rotation_from_axes(hand: Hand, normal_world, fingers_world) -> np.ndarray:
    """(3, 3) R_world_wrist putting the palm normal on ``normal_world`` and the finger
    direction as close to ``fingers_world`` as is orthogonal to it (thumb side completes it)."""
    n = unit(normal_world)
    f = unit(np.asarray(fingers_world, float) - n * (n @ fingers_world))
    t = np.cross(f, n)
    wrist = np.stack([hand.palm_normal, hand.thumb_direction, hand.finger_direction], 1)
    return np.stack([n, t, f], 1) @ wrist.T


def link_point(hand: Hand, q: np.ndarray, link: str, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(3,) wrist-frame position of ``offset`` (link frame, m) on ``link`` at joints q (D,)."""
    w = np.r_[np.zeros(3), 1.0, 0.0, 0.0, 0.0, np.asarray(q, float)]
    T = fk(hand, w)[hand.links.index(link)]
    return T[:3, :3] @ np.asarray(offset, float) + T[:3, 3]


def wrist_position(R: np.ndarray, p_wrist, p_world) -> np.ndarray:
    """(3,) wrist position putting the wrist-frame point ``p_wrist`` at ``p_world`` (m)."""
    return np.asarray(p_world, float) - R @ np.asarray(p_wrist, float)


def approach_waypoints(
    pos: np.ndarray,
    R: np.ndarray,
    q_pre: np.ndarray,
    q_grasp: np.ndarray,
    direction,
    distance: float,
    n_waypoints: int = 10,
    close_from: float = 0.6,
) -> np.ndarray:
    """(n, 7+D) straight approach to ``pos`` along ``direction`` from ``distance`` m back.

    The orientation is fixed; the joints stay at the pre-grasp ``q_pre`` for the first
    ``close_from`` of the path, then move linearly to ``q_grasp`` at the last waypoint, so the
    fingers close onto the object only over the approach's last few centimetres.
    """
    if not 0.0 <= close_from < 1.0:
        raise ConfigError(f"close_from must be in [0, 1); got {close_from}")
    d = unit(direction)
    u = np.linspace(0.0, 1.0, n_waypoints)
    p = np.asarray(pos, float)[None] - (1.0 - u)[:, None] * distance * d
    s = np.clip((u - close_from) / (1.0 - close_from), 0.0, 1.0)[:, None]
    q = np.asarray(q_pre, float)[None] + s * (np.asarray(q_grasp, float) - q_pre)[None]
    quat = np.broadcast_to(matrix_to_quat(R), (n_waypoints, 4))
    return np.concatenate([p, quat, q], axis=1)
