"""Scripted grasps from a hand's documented wrist frame: test fixtures and demonstration seeds.

The wrist frame of a hand spec has three named axes (``Hand.palm_normal``, ``finger_direction``,
``thumb_direction``). A side power grasp of an upright cylinder puts the palm normal horizontal
towards the axis, the thumb direction up (so the fingers curl around the cylinder in a horizontal
plane and the thumb closes on its upper part), and the palm a small gap from the surface.
Distances come from the palm link's geoms, so nothing here assumes a joint count.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ddg.errors import ConfigError
from ddg.geometry import matrix_to_quat

if TYPE_CHECKING:
    from ddg.hands import Hand

__all__ = ["palm_extents", "power_grasp_for_cylinder", "straight_approach"]


def _body_id(m: mujoco.MjModel, name: str) -> int:
    """Body id by name, allowing a prefix the hand model may add (``"hand/palm"``)."""
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
    if i >= 0:
        return i
    for b in range(m.nbody):
        if m.body(b).name.endswith("/" + name):
            return b
    raise ConfigError(f"hand model has no body {name!r}")


def _support(m: mujoco.MjModel, g: int, R: np.ndarray, a: np.ndarray) -> float:
    """Half-extent of geom g (rotation R in the wrist frame) along the unit wrist axis a, m."""
    size = m.geom_size[g]
    la = R.T @ a
    t = m.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(np.abs(la) @ size)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(size[0])
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(size[0] + size[1] * abs(la[2]))
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(size[0] * np.sqrt(max(0.0, 1.0 - la[2] ** 2)) + size[1] * abs(la[2]))
    return float(m.geom_rbound[g])


def palm_extents(hand: Hand) -> dict[str, tuple[float, float]]:
    """Extent of the palm plate along each wrist axis, m: ``{"normal": (lo, hi),
    "fingers": (lo, hi), "thumb": (lo, hi)}`` in the wrist frame.

    The palm plate is the largest geom of the palm link (a forearm stub on the same body is not
    part of the grasping surface).
    """
    m = hand.model
    d = mujoco.MjData(m)
    d.qpos[3] = 1.0
    mujoco.mj_kinematics(m, d)
    palm, root = _body_id(m, hand.spec.palm), _body_id(m, hand.root)
    geoms = np.flatnonzero(m.geom_bodyid == palm)
    if len(geoms) == 0:
        raise ConfigError(f"palm link {hand.spec.palm!r} of hand {hand.name!r} has no geoms")
    g = int(geoms[np.argmax(m.geom_rbound[geoms])])
    R_root = d.xmat[root].reshape(3, 3)
    R = R_root.T @ d.geom_xmat[g].reshape(3, 3)
    c = R_root.T @ (d.geom_xpos[g] - d.xpos[root])
    axes = {
        "normal": hand.palm_normal,
        "fingers": hand.finger_direction,
        "thumb": hand.thumb_direction,
    }
    out = {}
    for k, a in axes.items():
        r = _support(m, g, R, a)
        out[k] = (float(c @ a) - r, float(c @ a) + r)
    return out


def straight_approach(
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
    q: np.ndarray,
    direction: np.ndarray,
    distance: float,
    n_waypoints: int = 10,
    q_start: np.ndarray | None = None,
) -> np.ndarray:
    """Waypoints (n, 7+D) moving the wrist in a straight line to ``pos`` along ``direction``.

    Starts ``distance`` m back from ``pos`` (against the unit ``direction``), orientation fixed,
    joints linear from ``q_start`` (default ``q``) to ``q``.
    """
    if n_waypoints < 1:
        raise ConfigError(f"n_waypoints must be >= 1; got {n_waypoints}")
    direction = np.asarray(direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    q = np.asarray(q, dtype=np.float64)
    q0 = q if q_start is None else np.asarray(q_start, dtype=np.float64)
    u = np.linspace(0.0, 1.0, n_waypoints)[:, None] if n_waypoints > 1 else np.ones((1, 1))
    p = np.asarray(pos, dtype=np.float64) - (1.0 - u) * distance * direction
    quat = np.broadcast_to(np.asarray(quat_wxyz, dtype=np.float64), (n_waypoints, 4))
    return np.concatenate([p, quat, q0 + u * (q - q0)], axis=1)


def power_grasp_for_cylinder(
    hand: Hand,
    centre: np.ndarray,
    radius: float,
    height: float,
    approach_yaw: float = 0.0,
    gap: float = 0.006,
    standoff: float = 0.1,
    n_waypoints: int = 10,
    clearance: float = 0.012,
    depth_fraction: float = 0.8,
    grip_height: float | None = None,
    q_open: np.ndarray | None = None,
) -> np.ndarray:
    """Waypoints (n_waypoints, 7+D) of a side power grasp of an upright cylinder.

    Args:
        hand: the hand; its wrist-frame axes and palm geoms place the grasp.
        centre: (3,) centre of the cylinder's base on the table, m (world frame).
        radius: cylinder radius, m.
        height: cylinder height, m.
        approach_yaw: direction the palm faces, rad about world z (0: approach along +x).
        gap: palm-to-surface distance at the grasp, m.
        standoff: length of the straight approach, m.
        n_waypoints: waypoints in the trajectory (the paper: 10).
        clearance: smallest height of the palm's lower edge above the table, m.
        depth_fraction: where the cylinder's axis crosses the palm, as a fraction of the palm's
            length from the wrist towards the knuckles.
        grip_height: height of the wrist above the cylinder's base, m (default: 0.7 × height,
            raised if the palm would come within ``clearance`` of the table). High enough that
            the open thumb passes over the top of a can-sized cylinder.
        q_open: joints (D,) during the approach, rad (default: every joint at its lower limit,
            fingers straight and the thumb fully open, so nothing brushes the cylinder).

    The hand stays open along the approach; closing (``Hand.close_target``) wraps the fingers.
    """
    centre = np.asarray(centre, dtype=np.float64)
    if centre.shape != (3,):
        raise ConfigError(f"centre must have shape (3,); got {centre.shape}")
    if not (radius > 0 and height > 0):
        raise ConfigError(f"radius and height must be > 0 m; got {radius}, {height}")
    ext = palm_extents(hand)
    approach = np.array([np.cos(approach_yaw), np.sin(approach_yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    # World directions of the wrist's palm normal, thumb side and finger axes.
    n_w, t_w = approach, up
    f_w = np.cross(n_w, t_w)
    R_wrist_axes = np.stack([hand.palm_normal, hand.thumb_direction, hand.finger_direction], 1)
    R_world_axes = np.stack([n_w, t_w, f_w], 1)
    R = R_world_axes @ R_wrist_axes.T
    lo_f, hi_f = ext["fingers"]
    depth = lo_f + depth_fraction * (hi_f - lo_f)
    reach = ext["normal"][1] + gap + radius
    z_grip = 0.7 * height if grip_height is None else grip_height
    z = max(centre[2] + z_grip, centre[2] - ext["thumb"][0] + clearance)
    axis_point = np.array([centre[0], centre[1], z])
    pos = axis_point - reach * n_w - depth * f_w
    return straight_approach(
        pos,
        matrix_to_quat(R),
        hand.lower if q_open is None else q_open,
        n_w,
        standoff,
        n_waypoints=n_waypoints,
    )
