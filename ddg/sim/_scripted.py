"""Scripted grasps from a hand's documented wrist frame: test fixtures and demonstration seeds.

The wrist frame of a hand spec has three named axes (``Hand.palm_normal``, ``finger_direction``,
``thumb_direction``). A side power grasp of an upright cylinder puts the palm normal horizontal
towards the axis, the thumb direction up (so the fingers curl around the cylinder in a horizontal
plane; the opposable thumb, at the palm's base, wraps it from the other side), and the palm a
small gap from the surface. A pinch of a thin plate's edge puts the forefinger's distal pad on
one face and the thumb's tip on the other (:func:`pinch_grasp_for_plate`).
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

__all__ = [
    "FORE_PINCH_IN",
    "palm_extents",
    "pinch_config",
    "pinch_grasp_for_plate",
    "power_grasp_for_cylinder",
    "straight_approach",
]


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
        grip_height: height of the wrist above the cylinder's base, m (default: 0.5 × height,
            raised if the palm would come within ``clearance`` of the table), so that the
            thumb, on the thumb side of the palm's base, closes on the cylinder's upper part.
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
    z_grip = 0.5 * height if grip_height is None else grip_height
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


def _capsule(hand: Hand, link: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(p0 (3,), p1 (3,), radius m): the axis of ``link``'s capsule geom in the link frame."""
    m = hand.model
    b = _body_id(m, link)
    for g in np.flatnonzero(m.geom_bodyid == b):
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            half = R.reshape(3, 3)[:, 2] * m.geom_size[g, 1]
            return m.geom_pos[g] - half, m.geom_pos[g] + half, float(m.geom_size[g, 0])
    raise ConfigError(f"link {link!r} of hand {hand.name!r} has no capsule geom")


def _closest(a0, a1, b0, b1) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (..., 3) on segments a0-a1 and b0-b1 (..., 3), by dense sampling."""
    s = np.linspace(0.0, 1.0, 17)
    pa = a0[..., None, :] + s[:, None] * (a1 - a0)[..., None, :]
    pb = b0[..., None, :] + s[:, None] * (b1 - b0)[..., None, :]
    d = np.linalg.norm(pa[..., :, None, :] - pb[..., None, :, :], axis=-1)
    flat = d.reshape(*d.shape[:-2], -1).argmin(-1)
    i, j = np.unravel_index(flat, d.shape[-2:])
    take = np.take_along_axis
    return (
        take(pa, i[..., None, None].repeat(3, -1), -2)[..., 0, :],
        take(pb, j[..., None, None].repeat(3, -1), -2)[..., 0, :],
    )


FORE_PINCH_IN = (1.05, 1.15, 1.25, 1.35, 1.45, 1.5708)
"""Forefinger knuckle (IN) angles the scripted pinch tries, rad (ABD 0, OUT = TIP at their lower
limits): a nearly straight forefinger whose distal pad faces the palm's base."""


def pinch_config(
    hand: Hand, thickness: float, pad_point: float = 0.6
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Thumb-forefinger pinch of a plate ``thickness`` m thick, in the wrist frame.

    Searches the forefinger's knuckle over :data:`FORE_PINCH_IN` and the thumb (ABD 0,
    TIP = OUT) over its range for the configuration whose distal capsules are ``thickness``
    apart, the thumb's pad or tip meeting the forefinger's pad squarely, ``pad_point`` of the
    way along the forefinger's distal phalanx. Other fingers: curled (upper limits, ABD 0).
    Returns (q (D,) rad, contact (3,) mid-plate point m, normal (3,) unit from the forefinger
    to the thumb, along (3,) unit in the plate towards the forefinger's tip).
    """
    from ddg.hands import fk

    names = list(hand.joint_names)
    q0 = hand.upper.copy()
    for f in ("thumb", "fore", "middle", "ring", "little"):
        q0[names.index(f"{f}_ABD")] = 0.0
    fi, fo, ft = (names.index(f"fore_{j}") for j in ("IN", "OUT", "TIP"))
    ti, to, tt = (names.index(f"thumb_{j}") for j in ("IN", "OUT", "TIP"))
    g_f, g_in, g_out = np.meshgrid(
        np.clip(FORE_PINCH_IN, hand.lower[fi], hand.upper[fi]),
        np.linspace(hand.lower[ti], hand.upper[ti], 48),
        np.linspace(hand.lower[to], 0.6 * hand.upper[to], 24),
        indexing="ij",
    )
    q = np.repeat(q0[None], g_in.size, 0)
    q[:, fi], q[:, fo], q[:, ft] = g_f.ravel(), hand.lower[fo], hand.lower[ft]
    q[:, ti], q[:, to], q[:, tt] = g_in.ravel(), g_out.ravel(), g_out.ravel()
    T = fk(hand, np.concatenate([np.broadcast_to([0, 0, 0, 1.0, 0, 0, 0], (len(q), 7)), q], 1))
    caps = {}
    for f in ("thumb", "fore"):
        link = hand.finger_links[f][-1]
        p0, p1, r = _capsule(hand, link)
        Tl = T[:, hand.links.index(link)]
        caps[f] = (Tl[:, :3, :3] @ p0 + Tl[:, :3, 3], Tl[:, :3, :3] @ p1 + Tl[:, :3, 3], r, Tl)
    f0, f1 = caps["fore"][:2]
    a, b = _closest(f0, f1, caps["thumb"][0], caps["thumb"][1])
    d = np.linalg.norm(b - a, axis=1)
    n = (b - a) / np.maximum(d[:, None], 1e-9)
    gap = d - caps["fore"][2] - caps["thumb"][2]
    Tf, Tt = caps["fore"][3], caps["thumb"][3]
    fore_pad = np.einsum("ni,ni->n", n, Tf[:, :3, 0])
    thumb_pad = np.maximum(
        -np.einsum("ni,ni->n", n, Tt[:, :3, 0]), -np.einsum("ni,ni->n", n, Tt[:, :3, 2])
    )
    s = np.einsum("ni,ni->n", a - f0, f1 - f0) / np.einsum("ni,ni->n", f1 - f0, f1 - f0)
    score = fore_pad + thumb_pad - 400.0 * np.abs(gap - thickness) - 2.0 * np.abs(s - pad_point)
    k = int(np.argmax(score))
    if abs(gap[k] - thickness) > 0.001 or fore_pad[k] < 0.7:
        raise ConfigError(f"hand {hand.name!r} has no thumb-forefinger pinch of {thickness} m")
    contact = a[k] + n[k] * (caps["fore"][2] + 0.5 * gap[k])
    along = Tf[k, :3, 2] - n[k] * (n[k] @ Tf[k, :3, 2])
    return q[k], contact, n[k], along / np.linalg.norm(along)


def pinch_grasp_for_plate(
    hand: Hand,
    grip: np.ndarray,
    normal: np.ndarray,
    up: np.ndarray,
    thickness: float,
    lateral: float = 0.003,
    standoff: float = 0.08,
    n_waypoints: int = 10,
    close_from: float = 0.6,
    opening: tuple[float, float] = (0.03, 0.3),
    thumb_open: bool = False,
) -> np.ndarray:
    """Waypoints (n_waypoints, 7+D) of a thumb-forefinger pinch of a thin plate's free edge.

    Args:
        hand: a hand with "thumb" and "fore" fingers (the dlr2's opposable thumb).
        grip: (3,) world point in the plate's mid-surface to pinch, m (a little in from the edge).
        normal: (3,) world plate normal (the thumb ends on its + side).
        up: (3,) world direction in the plate from ``grip`` towards the free edge (e.g. a
            utensil's handle top); the hand comes from there, the fingertip pointing along -up.
        thickness: plate thickness at ``grip``, m.
        lateral: shift of the plate's mid-line from the pinch contact towards the thumb side, m
            (away from the curled middle finger).
        standoff: length of the straight approach along -up, m.
        n_waypoints: waypoints in the trajectory.
        close_from: fraction of the approach before thumb and forefinger start closing.
        opening: how far (thumb, forefinger) are opened at the knuckle (IN) along the
            approach, rad; the plate's edge slides in between them. The thumb, opened only a
            little, is in place first; the forefinger then closes the plate onto it.
        thumb_open: keep the thumb at its lower limits (a grasp that should fail; for tests).

    The approach holds the pre-shape and closes thumb and forefinger linearly onto the plate
    over its last part; the trial's closing then squeezes.
    """
    grip, normal, up = (np.asarray(v, dtype=np.float64) for v in (grip, normal, up))
    for name, v in (("grip", grip), ("normal", normal), ("up", up)):
        if v.shape != (3,):
            raise ConfigError(f"{name} must have shape (3,); got {v.shape}")
    if not 0 < thickness < 0.02:
        raise ConfigError(f"thickness must be in (0, 0.02) m; got {thickness}")
    q, c, n_w, v_w = pinch_config(hand, thickness)
    n = normal / np.linalg.norm(normal)
    down = -(up - n * (n @ up))
    down /= np.linalg.norm(down)
    R = np.stack([n, down, np.cross(n, down)], 1) @ np.stack([n_w, v_w, np.cross(n_w, v_w)], 1).T
    pos = grip - R @ (c + lateral * hand.thumb_direction)
    names = list(hand.joint_names)
    q_open = q.copy()
    for f, o in zip(("thumb", "fore"), opening, strict=True):
        i = names.index(f"{f}_IN")
        q_open[i] = max(hand.lower[i], q[i] - o)
    if thumb_open:
        idx = [i for i, j in enumerate(names) if j.startswith("thumb_")]
        q[idx] = q_open[idx] = hand.lower[idx]
    w = straight_approach(pos, matrix_to_quat(R), q, -up, standoff, n_waypoints, q_open)
    s = np.clip((np.linspace(0, 1, n_waypoints) - close_from) / (1 - close_from), 0, 1)
    w[:, 7:] = q_open + s[:, None] * (q - q_open)
    return w
