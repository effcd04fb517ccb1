"""The ten scripted grasp recipes: wrist pose and finger closing from the object's geometry.

Each recipe reads the placed object (its world mesh, bounding box and object-frame axes) and
returns a :class:`~ddg.gm.demos._plan.GraspPlan`. Nothing is tuned to one random scene: poses
follow from the object's size and orientation, the closing stops where the fingers touch.
dlr2 wrist frame: x palm normal, y thumb side, z fingers; the thumb closes across the palm
(towards -y) near the palm's base, the fingers curl towards +x.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ddg.geometry import matrix_to_quat, quat_to_matrix
from ddg.gm.demos._contact import ObjectDistance, link_distances, link_points
from ddg.gm.demos._plan import GraspPlan, finger_config
from ddg.gm.demos._poses import link_point, rotation_from_axes, unit, wrist_position
from ddg.hands import fk
from ddg.sim import power_grasp_for_cylinder

if TYPE_CHECKING:
    import trimesh

    from ddg.hands import Hand
    from ddg.objects import ObjectModel
    from ddg.scene import Scene

__all__ = ["RECIPES", "Setup"]

_Z = np.array([0.0, 0.0, 1.0])
_PAD = 0.0095
"""Radius of a distal (pad) capsule, m."""


@dataclasses.dataclass(frozen=True, eq=False)
class Setup:
    """What a recipe reads: the hand, the object, its scene and its placed world mesh."""

    hand: Hand
    obj: ObjectModel
    scene: Scene
    mesh: trimesh.Trimesh

    @property
    def R_obj(self) -> np.ndarray:
        """(3, 3) object-frame axes in the world (columns)."""
        return quat_to_matrix(np.asarray(self.scene.quat_wxyz))

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) world bounding box of the placed object, m."""
        return np.asarray(self.mesh.bounds)

    @property
    def size(self) -> np.ndarray:
        """(3,) scaled object-frame extents (x, y, z), m."""
        return np.asarray(self.obj.mesh.extents) * self.scene.scale

    @property
    def axis_xy(self) -> np.ndarray:
        """(3,) world position of the object's vertical axis at the table (z = 0)."""
        return np.r_[np.asarray(self.scene.position)[:2], 0.0]


def power(s: Setup) -> GraspPlan:
    """Power: side power grasp of an upright can. The palm faces the can's axis, the fingers
    wrap around it in horizontal planes, the thumb closes over its upper part; all five close
    from the open hand until they touch."""
    h = s.hand
    radius = 0.5 * float(max(s.size[0], s.size[1]))
    w = power_grasp_for_cylinder(h, s.axis_xy, radius, float(s.size[2]))
    return _fist_wrap(h, w, f"side power grasp of a cylinder of radius {radius:.3f} m")


def _finger_points(h: Hand, q: np.ndarray, finger: str) -> np.ndarray:
    """(P, 3) wrist-frame surface points of ``finger``'s links at joints q (D,), m."""
    T = fk(h, np.r_[np.zeros(3), 1.0, 0.0, 0.0, 0.0, q])
    pts = link_points(h)
    return np.vstack(
        [pts[i] @ T[i, :3, :3].T + T[i, :3, 3] for i, f in enumerate(h.link_finger) if f == finger]
    )


def _fist_pinch(
    s: Setup,
    n: np.ndarray,
    f: np.ndarray,
    centre: np.ndarray,
    th: float,
    fingers: tuple[str, ...],
    what: str,
) -> GraspPlan:
    """A plate-like part pinched between the curled fingertips and the thumb lying under them.

    The dlr2's fingertips, fully curled, come down 17 mm from its thumb laid across the palm's
    base (thumb at its lower ABD limit, so the fingers' push is held by the joint limit, not
    the soft ABD actuator): a wall up to ~15 mm thick fits between them, 6.5 cm out along the
    palm normal. ``n``, ``f``: world palm normal and finger direction (the wall's thickness
    runs along the fingers); ``centre``: (3,) the wall's mid-point to pinch, m.
    """
    h = s.hand
    R = rotation_from_axes(h, n, f)
    thumb = (-0.2618, 1.0, 0.6, 0.6)
    closed = {g: (0.0, 1.5708, 1.0, 1.0) for g in fingers}
    q_to = finger_config(h, "fist", thumb=thumb, **closed)
    opened = {g: (0.0, 0.5, 0.2, 0.2) for g in fingers}
    q_pre = finger_config(h, "fist", thumb=(-0.2618, 0.2, 0.1, 0.1), **opened)
    x_pad = 0.065
    y = float(np.mean([link_point(h, q_to, g + "_proximal")[1] for g in fingers]))
    p = _finger_points(h, q_to, "thumb")
    z_thumb = float(p[np.abs(p[:, 0] - x_pad) < 0.01, 2].max())
    grip = np.array([x_pad, y, z_thumb + 0.5 * th + 0.001])
    position = wrist_position(R, grip, centre)
    # A flared or sloped wall can reach into the thumb: back the hand off along the fingers.
    thumb_links = [i for i, g in enumerate(h.link_finger) if g == "thumb"]
    w = np.r_[position, matrix_to_quat(R), q_to]
    d = link_distances(h, w, ObjectDistance(s.mesh), thumb_links)
    position = position - R[:, 2] * max(0.0, 0.002 - float(d.min()))
    return GraspPlan(
        position=position,
        R=R,
        q_pre=q_pre,
        q_to=q_to,
        fingers=fingers,
        direction=R[:, 0],
        notes=f"thumb under, {'+'.join(fingers)} over {what} ({th * 1000:.0f} mm thick)",
    )


def _wall(s: Setup, depth: float, azimuth: float = 0.0, from_bottom: bool = False):
    """A revolved vessel's wall ``depth`` m below its rim (or above its base), on the side at
    ``azimuth`` rad (object frame, from +x): (world mid-wall point (3,), outward radial
    direction (3,), wall thickness m), from the mesh's horizontal cross-section there."""
    lo, hi = (float(z) for z in s.obj.mesh.bounds[:, 2])
    z = lo + depth / s.scene.scale if from_bottom else hi - depth / s.scene.scale
    ring = s.obj.mesh.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0]).vertices
    r = np.hypot(ring[:, 0], ring[:, 1])
    r_out = float(r.max())
    r_in = float(r[r > 0.5 * r_out].min())
    d_obj = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    mid = d_obj * 0.5 * (r_in + r_out) + np.array([0.0, 0.0, z])
    return _to_world(s, mid), s.R_obj @ d_obj, s.scene.scale * (r_out - r_in)


def _tilted(out: np.ndarray, tilt: float) -> tuple[np.ndarray, np.ndarray]:
    """Palm normal and finger direction for a hand over a wall whose outward normal is ``out``:
    tilt 0 is palm down with the fingers pointing inward; tilt > 0 (rad) swings the palm to
    face inward (the hand comes more from the side)."""
    n0, f0 = -_Z, -out
    c, sn = np.cos(tilt), np.sin(tilt)
    return unit(c * n0 + sn * f0), unit(c * f0 - sn * n0)


def _vessel_pinch(s, depth, tilt_deg, fingers, what, from_bottom=False) -> GraspPlan:
    """:func:`_fist_pinch` of a revolved vessel's wall (see :func:`_wall`, :func:`_tilted`)."""
    centre, out, th = _wall(s, depth, from_bottom=from_bottom)
    n, f = _tilted(out, np.radians(tilt_deg))
    return _fist_pinch(s, n, f, centre, th, fingers, what)


_FOUR = ("fore", "middle", "ring", "little")


def rim(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Rim: from above over a cup's rim: palm down, the four fingers reach over the rim and
    curl down inside the cup, pinching its wall (12 mm below the rim) against the thumb,
    which lies along the outside of the wall under the palm."""
    return _vessel_pinch(s, depth, tilt, _FOUR, "a cup's rim wall, from above")


def rim_side(s: Setup, depth: float = 0.015, tilt: float = 50.0) -> GraspPlan:
    """Rim side: a bowl's rim from the side: the hand tilted 50 degrees from palm-down towards
    the bowl, the forefinger, middle and ring finger inside the bowl pressing its wall out
    against the thumb outside (little finger curled)."""
    fingers = ("fore", "middle", "ring")
    return _vessel_pinch(s, depth, tilt, fingers, "a bowl's rim wall, from the side")


def pinch(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Pinch: thumb and forefinger alone pinch a thin part: a teacup's wall 12 mm under its
    rim, from above, the forefinger tip inside, the thumb outside under the palm; the other
    three fingers stay curled out of the way."""
    return _vessel_pinch(s, depth, tilt, ("fore",), "a thin wall")


def pinch_support(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Pinch support: a pinch with a supporting finger: the forefinger and the thumb pinch a
    teacup's thin wall under its rim, from above, and the middle finger beside the forefinger
    presses the wall too, backing the pinch up; ring and little finger curled."""
    return _vessel_pinch(s, depth, tilt, ("fore", "middle"), "a thin wall, supported")


def power_tube(s: Setup) -> GraspPlan:
    """Power tube: all fingers wrap a thin upright tube: the top of a spatula's handle in its
    stand, gripped like a stick (palm facing the handle, fingers curling round it in
    horizontal planes, the thumb closing over them); the handle's thickness sets the radius."""
    h = s.hand
    radius = 0.5 * float(np.hypot(s.size[0] * 0.35, s.size[1]))
    top = s.bounds[1, 2]
    centre = np.r_[s.bounds.mean(0)[:2], 0.0]
    w = power_grasp_for_cylinder(
        h, centre, radius, top, grip_height=top - 0.075, depth_fraction=0.9, gap=0.004
    )
    return _fist_wrap(
        h, w, f"wrap of an upright handle, radius {radius * 1000:.0f} mm, 75 mm below its top"
    )


def tripod(s: Setup) -> GraspPlan:
    """Tripod: thumb, forefinger and middle finger close round the top of a salt shaker (its
    cap) from above, the palm down just over it; ring and little finger stay curled. The
    cap's centre, 20 mm below the top, sits under the palm between the three fingertips."""
    h = s.hand
    depth = 0.02
    n = -_Z
    R = rotation_from_axes(h, n, s.R_obj[:, 0])
    centre_w = np.array([0.015 + 0.008 + depth, 0.022, 0.07])
    centre = np.r_[s.bounds.mean(0)[:2], s.bounds[1, 2] - depth]
    three = ("thumb", "fore", "middle")
    q_to = finger_config(
        h, "fist", thumb=(0.2618, 1.5708, 1.0, 1.0), fore=(0.0, 1.5708, 1.2, 1.2),
        middle=(0.0, 1.5708, 1.2, 1.2),
    )  # fmt: skip
    q_pre = finger_config(h, "fist", thumb=(0.2618, 0.2, 0.1, 0.1), fore=(0.0, 0.2, 0.1, 0.1),
                          middle=(0.0, 0.2, 0.1, 0.1))  # fmt: skip
    return GraspPlan(
        position=wrist_position(R, centre_w, centre),
        R=R,
        q_pre=q_pre,
        q_to=q_to,
        fingers=three,
        direction=n,
        notes=f"three-finger grasp of a {s.size[0] * 1000:.0f} mm wide top from above",
    )


def _pan_handle(s: Setup, out: float):
    """A pan's handle ``out`` m beyond the handle's root (object +x, past the rim): (world
    centre (3,), world unit axis (3,) pointing away from the pan, radius m)."""
    v = s.obj.mesh.vertices
    # Handle: the mesh's part beyond the pan's rim along +x (object frame).
    rim = 0.5 * float(s.obj.mesh.extents[1])
    hv = v[v[:, 0] > rim + 0.015]
    x0 = float(hv[:, 0].min())
    sel = hv[np.abs(hv[:, 0] - (x0 + out)) < 0.012]
    c_obj = 0.5 * (sel.min(0) + sel.max(0))
    rh = 0.5 * s.scene.scale * float(sel[:, 1].max() - sel[:, 1].min())
    # The handle rises away from the pan: its principal axis, not the object's x axis.
    u, _, _ = np.linalg.svd((hv - hv.mean(0)).T @ (hv - hv.mean(0)))
    along = s.R_obj @ (u[:, 0] * np.sign(u[0, 0]))
    return _to_world(s, c_obj), along, rh


def power_edge(s: Setup) -> GraspPlan:
    """Power edge: a power grasp of an object's edge: a frying pan's handle, gripped from
    above 60 mm out from the pan, the palm on the handle and the four fingers wrapping round
    its side and under it; the thumb is folded across the palm's base."""
    h = s.hand
    c, along, rh = _pan_handle(s, 0.06)
    n = -unit(_Z - along * (along @ _Z))
    R = rotation_from_axes(h, n, np.cross(_Z, along))
    grip = np.array([0.015 + rh + 0.004, 0.0, 0.075])
    # The thumb is folded across the palm's base: open, it would point down into the handle.
    folded = (0.0, 1.5708, 1.4835, 1.4835)
    return GraspPlan(
        position=wrist_position(R, grip, c),
        R=R,
        q_pre=finger_config(h, "open", thumb=folded),
        q_to=finger_config(h, "fist", thumb=folded),
        fingers=_FOUR,
        direction=n,
        notes=f"wrap of a pan handle (radius {rh * 1000:.0f} mm) 60 mm out from the pan",
    )


def pinch_bottom(s: Setup, clearance: float = 0.008) -> GraspPlan:
    """Pinch bottom: thumb, forefinger and middle finger pinch a bowl's wall as low down as the
    hand allows: palm down over the rim, the fingertips inside, the thumb outside under the
    palm, and the pinch point lowered until the thumb (which reaches furthest down) is
    ``clearance`` m above the table; on a deep bowl that is the wall's lower half."""
    h = s.hand
    fingers = ("fore", "middle")
    q = finger_config(h, "fist", thumb=(-0.2618, 1.0, 0.6, 0.6))
    reach = float(_finger_points(h, q, "thumb")[:, 0].max()) - 0.065
    z_grip = clearance + reach + _PAD
    depth = float(s.bounds[1, 2]) - z_grip
    plan = _vessel_pinch(s, depth, 0.0, fingers, "a bowl's lower wall")
    return dataclasses.replace(plan, notes=f"{plan.notes}, {z_grip * 1000:.0f} mm above the table")


def _to_world(s: Setup, p_obj: np.ndarray) -> np.ndarray:
    """(3,) world position of an unscaled object-frame point (m)."""
    T = s.scene.T_world_object
    return T[:3, :3] @ (s.scene.scale * np.asarray(p_obj, float)) + T[:3, 3]


def handle(s: Setup, depth: float = 0.09, height: float = 0.5) -> GraspPlan:
    """Handle: a jug held by its loop handle: the palm on the outside of the handle's bar
    (found as the mesh's part beyond the body's radius; the handle is on -x), facing the jug,
    the bar at the middle of the palm's depth; the four fingers curl round the bar and on
    round the body beside it (the loop's opening, ~2 cm, is narrower than two dlr2 fingers),
    the thumb closes over the top."""
    h = s.hand
    v = s.obj.mesh.vertices
    body = float(np.abs(v[:, 1]).max())
    out = v[v[:, 0] < -body - 0.004]
    z_mid = out[:, 2].min() + height * (out[:, 2].max() - out[:, 2].min())
    band = out[np.abs(out[:, 2] - z_mid) < 0.01]
    x_out, x_in = float(band[:, 0].min()), float(band[:, 0].max())
    r_bar = 0.5 * float(band[:, 1].max() - band[:, 1].min())
    bar = _to_world(s, np.array([x_out + r_bar, 0.0, z_mid]))
    n = unit(s.R_obj[:, 0] - _Z * (_Z @ s.R_obj[:, 0]))
    R = rotation_from_axes(h, n, np.cross(n, _Z))
    grip = np.array([0.0105 + s.scene.scale * r_bar + 0.003, 0.0, depth])
    return GraspPlan(
        position=wrist_position(R, grip, bar),
        R=R,
        q_pre=finger_config(h, "open"),
        q_to=finger_config(h, "fist"),
        fingers=("thumb", "fore", "middle", "ring", "little"),
        direction=n,
        notes=(
            f"fingers through a loop handle (bar radius {r_bar * 1000:.0f} mm, "
            f"{(x_in - x_out) * 1000:.0f} mm deep) at mid-height"
        ),
    )


RECIPES = {
    "pinch_support": pinch_support,
    "pinch": pinch,
    "pinch_bottom": pinch_bottom,
    "rim_side": rim_side,
    "rim": rim,
    "power_edge": power_edge,
    "power": power,
    "power_tube": power_tube,
    "handle": handle,
    "tripod": tripod,
}
"""Grasp type name -> recipe."""


def _fist_wrap(h, waypoints: np.ndarray, notes: str) -> GraspPlan:
    """A wrap with all five fingers, from the open hand to a fist, at the last waypoint's pose
    (approach along the palm normal)."""
    R = quat_to_matrix(waypoints[-1, 3:7])
    return GraspPlan(
        position=waypoints[-1, :3],
        R=R,
        q_pre=h.lower,
        q_to=finger_config(h, "fist"),
        fingers=("thumb", "fore", "middle", "ring", "little"),
        direction=R[:, 0],
        notes=notes,
    )
