"""Batched forward kinematics from a compiled MjModel's body tree (numpy; torch in _fk_torch).

For body b with parent p, MuJoCo's kinematics is ``T_world_b = T_world_p @ T(body_pos,
body_quat) @ prod_j [T(jnt_pos) @ Rot(jnt_axis, q_j - qpos0_j) @ T(-jnt_pos)]`` over the body's
hinges in order; the root's free joint sets ``T_world_root`` from the waypoint pose directly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ddg.errors import HandError
from ddg.hands._mjcf import MODEL_PREFIX

if TYPE_CHECKING:
    from ddg.hands._hand import Hand

__all__ = ["KinematicTree", "fk", "kinematic_tree"]


@dataclass(frozen=True)
class KinematicTree:
    """The hand's body tree in arrays. Bodies are model bodies 1.. (root first, parents first).

    parent (B,) int (-1 for the root); R_local (B, 3, 3), t_local (B, 3) parent->body;
    joints: (body index, waypoint index, axis (3,), anchor (3,), qpos0) per hinge, tree order;
    link_index (L,) body index of each of ``Hand.links``.
    """

    parent: np.ndarray
    R_local: np.ndarray
    t_local: np.ndarray
    joints: tuple[tuple[int, int, np.ndarray, np.ndarray, float], ...]
    link_index: np.ndarray

    def body_joints(self, b: int):
        return [j for j in self.joints if j[0] == b]


@cache
def _tree_cached(hand: Hand) -> KinematicTree:
    m = hand.model
    if m.body_parentid[1] != 0 or m.jnt_type[m.body_jntadr[1]] != mujoco.mjtJoint.mjJNT_FREE:
        raise HandError(f"hand {hand.name!r}: model body 1 must be the free-floating root")
    nb = m.nbody - 1
    R = np.zeros((nb, 3, 3))
    for b in range(nb):
        mujoco.mju_quat2Mat(R[b].reshape(9), m.body_quat[b + 1])
    widx = {m.joint(MODEL_PREFIX + n).id: 7 + i for i, n in enumerate(hand.joint_names)}
    joints = []
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        adr = m.jnt_qposadr[j]
        joints.append((int(m.jnt_bodyid[j]) - 1, widx[j], m.jnt_axis[j].copy(),
                       m.jnt_pos[j].copy(), float(m.qpos0[adr])))  # fmt: skip
    names = {n: b for b, n in enumerate(hand.body_names)}
    return KinematicTree(
        parent=m.body_parentid[1:].astype(int) - 1,
        R_local=R,
        t_local=m.body_pos[1:].copy(),
        joints=tuple(joints),
        link_index=np.array([names[n] for n in hand.links], dtype=int),
    )


def kinematic_tree(hand: Hand) -> KinematicTree:
    """The cached :class:`KinematicTree` of ``hand.model``."""
    return _tree_cached(hand)


def check_waypoints_shape(hand: Hand, shape: tuple[int, ...]) -> None:
    if len(shape) == 0 or shape[-1] != hand.waypoint_dim:
        raise HandError(
            f"waypoints have shape {tuple(shape)}; hand {hand.name!r} expects "
            f"(..., {hand.waypoint_dim}) = 7 pose numbers + {hand.n_joints} joints"
        )


def _quat_to_R(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]], dtype=float)


def fk(hand: Hand, waypoints: np.ndarray, all_bodies: bool = False) -> np.ndarray:
    """Link poses T_world_link for waypoints (..., 7+D) (m, wxyz, rad).

    Returns (..., L, 4, 4) float64 for ``hand.links`` or, with ``all_bodies``, (..., B, 4, 4)
    for ``hand.body_names``. The waypoint quaternion is normalised, as MuJoCo does.
    """
    w = np.asarray(waypoints, dtype=float)
    check_waypoints_shape(hand, w.shape)
    lead = w.shape[:-1]
    w = w.reshape(-1, w.shape[-1])
    tree = kinematic_tree(hand)
    nb = len(tree.parent)
    Rs: list[np.ndarray] = [None] * nb  # type: ignore[list-item]
    ps: list[np.ndarray] = [None] * nb  # type: ignore[list-item]
    eye = np.eye(3)
    for b in range(nb):
        if b == 0:
            R, p = _quat_to_R(w[:, 3:7]), w[:, :3]
        else:
            Rp, pp = Rs[tree.parent[b]], ps[tree.parent[b]]
            R = Rp @ tree.R_local[b]
            p = pp + Rp @ tree.t_local[b]
        for _, wi, axis, anchor, q0 in tree.body_joints(b):
            th = (w[:, wi] - q0)[:, None, None]
            K = _skew(axis)
            Rj = eye + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)
            p = p + np.einsum("nij,nj->ni", R, anchor - Rj @ anchor)
            R = R @ Rj
        Rs[b], ps[b] = R, p
    idx = np.arange(nb) if all_bodies else tree.link_index
    T = np.zeros((w.shape[0], len(idx), 4, 4))
    T[:, :, :3, :3] = np.stack([Rs[i] for i in idx], axis=1)
    T[:, :, :3, 3] = np.stack([ps[i] for i in idx], axis=1)
    T[:, :, 3, 3] = 1.0
    return T.reshape(*lead, len(idx), 4, 4)
