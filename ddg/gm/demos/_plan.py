"""A scripted grasp plan and how it becomes a demonstrated trajectory at contact.

A recipe (one per grasp type, :mod:`ddg.gm.demos._recipes`) turns the object's placed geometry
into a :class:`GraspPlan`: the final wrist pose, the pre-grasp ``h^t_c``, a closing target, the
fingers that close onto the object, and the approach. :func:`realise` closes those fingers
kinematically from ``h^t_c`` until they touch (the grasp configuration ``h^g_c``, before the
trial's squeeze) and lays out the 10 approach waypoints.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import ConfigError
from ddg.geometry import matrix_to_quat
from ddg.gm.demos._contact import (
    ObjectDistance,
    close_to_contact,
    finger_joint_indices,
    link_distances,
)
from ddg.gm.demos._poses import approach_waypoints

if TYPE_CHECKING:
    from ddg.hands import Hand

__all__ = ["GraspPlan", "finger_config", "realise"]

FINGERS = ("thumb", "fore", "middle", "ring", "little")


def finger_config(hand: Hand, base: str = "open", **fingers) -> np.ndarray:
    """(D,) joints: every finger from ``base`` ("open": lower limits with ABD 0; "fist": upper
    limits with ABD 0), then ``finger=(abd, in, out, tip)`` rad for each finger named."""
    if base not in ("open", "fist"):
        raise ConfigError(f"unknown base {base!r}; known: open, fist")
    q = (hand.lower if base == "open" else hand.upper).copy()
    for f in FINGERS:
        q[finger_joint_indices(hand, f)[0]] = 0.0
    for f, v in fingers.items():
        idx = finger_joint_indices(hand, f)
        if len(v) != len(idx):
            raise ConfigError(f"finger {f!r} takes {len(idx)} joint values; got {v}")
        q[idx] = v
    return np.clip(q, hand.lower, hand.upper)


@dataclasses.dataclass(frozen=True)
class GraspPlan:
    """A scripted grasp, world frame (m, rad).

    Attributes:
        position: (3,) final wrist position.
        R: (3, 3) final wrist orientation R_world_wrist.
        q_pre: (D,) pre-grasp ``h^t_c``: the approach's joints and the closing path's start.
        q_to: (D,) closing target: ``fingers`` close from q_pre towards it until contact;
            every other finger ends at its q_to value.
        fingers: fingers closed onto the object.
        direction: (3,) approach direction (unit), the wrist moves along it.
        distance: approach length, m.
        close_from: fraction of the approach before the fingers start closing.
        notes: what the recipe did, in words.
    """

    position: np.ndarray
    R: np.ndarray
    q_pre: np.ndarray
    q_to: np.ndarray
    fingers: tuple[str, ...]
    direction: np.ndarray
    distance: float = 0.1
    close_from: float = 0.6
    notes: str = ""

    @property
    def pose(self) -> np.ndarray:
        """(7,) final wrist position + wxyz quaternion."""
        return np.r_[self.position, matrix_to_quat(self.R)]


@dataclasses.dataclass(frozen=True)
class Realised:
    """A plan made concrete: waypoints (W, 7+D), h^t_c (D,), per-finger closing fraction,
    per-link distance (L,) to the object at the grasp, and the approach's clearance (m)."""

    waypoints: np.ndarray
    pregrasp: np.ndarray
    travelled: dict[str, float]
    link_distance: np.ndarray
    clearance: float


def realise(
    hand: Hand, plan: GraspPlan, dist: ObjectDistance, gap: float = 0.002, n_waypoints: int = 10
) -> Realised:
    """Close the plan's fingers to contact and lay out its approach (see the module doc)."""
    q_from = plan.q_pre.copy()
    for f in FINGERS:
        if f not in plan.fingers:
            idx = finger_joint_indices(hand, f)
            q_from[idx] = plan.q_to[idx]
    q_grasp, travelled = close_to_contact(
        hand, plan.pose, q_from, plan.q_to, dist, plan.fingers, gap=gap
    )
    w = approach_waypoints(
        plan.position,
        plan.R,
        plan.q_pre,
        q_grasp,
        plan.direction,
        plan.distance,
        n_waypoints,
        plan.close_from,
    )
    d = link_distances(hand, w, dist)
    # Clearance before the fingers start closing: the hand must not pass through the object.
    k = max(1, int(np.floor(plan.close_from * (n_waypoints - 1))) + 1)
    return Realised(w, plan.q_pre.copy(), travelled, d[-1], float(d[:k].min()))
