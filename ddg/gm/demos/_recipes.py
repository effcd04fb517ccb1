"""The ten scripted grasp recipes: wrist pose and finger closing from the object's geometry.

Each recipe reads the placed object (its world mesh, bounding box and object-frame axes) and
returns a :class:`~ddg.gm.demos._plan.GraspPlan`. Nothing is tuned to one random scene: poses
follow from the object's size and orientation, the closing stops where the fingers touch.
dlr2 wrist frame: x palm normal, y thumb side, z fingers; the fingers curl towards +x. The
opposable thumb is mounted at the palm's base on the thumb side: open it points out of the palm
(+x), closing swings it up towards the fingers, so its tip meets the curled forefinger's pad in
front of the palm (the pinch family, :func:`ddg.sim.pinch_config`) and in a wrap it closes on
the object from the side opposite the fingers.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ddg.geometry import quat_to_matrix
from ddg.gm.demos._contact import link_points
from ddg.gm.demos._plan import GraspPlan, finger_config
from ddg.gm.demos._poses import link_point, rotation_from_axes, unit, wrist_position
from ddg.hands import fk
from ddg.sim import pinch_config, power_grasp_for_cylinder

if TYPE_CHECKING:
    import trimesh

    from ddg.hands import Hand
    from ddg.objects import ObjectModel
    from ddg.scene import Scene

__all__ = ["RECIPES", "Setup"]

_Z = np.array([0.0, 0.0, 1.0])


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
    wrap around it in horizontal planes, the opposable thumb (open along the palm normal,
    beside the can) wraps it from the other side; all five close from the open hand until
    they touch."""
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


def _plate_pinch(
    s: Setup,
    grip: np.ndarray,
    out: np.ndarray,
    th: float,
    support: tuple[str, ...],
    what: str,
    tilt: float = 0.0,
) -> GraspPlan:
    """A thin wall pinched between the thumb's tip (outside) and the forefinger's distal pad
    (inside), from above, by the opposable thumb (:func:`ddg.sim.pinch_config`).

    ``grip``: (3,) world mid-wall point to pinch; ``out``: (3,) the wall's outward normal (the
    thumb's side); ``th``: wall thickness, m. The forefinger's tip points down the wall, the
    palm faces the wall's free edge (rim) from above; ``tilt`` (rad) swings the hand about the
    pinch line towards coming from the inside. ``support`` fingers (e.g. the middle finger)
    close onto the inside of the wall beside the forefinger; the rest stay curled.
    """
    h = s.hand
    q, c, n_w, v_w = pinch_config(h, th)
    n = unit(out)
    down = unit(-_Z + n * (n @ _Z))
    # Tilt: rotate the wrist about the pinch normal (the contact stays put).
    k = np.cross(n, down)
    down = np.cos(tilt) * down + np.sin(tilt) * k
    R = np.stack([n, down, np.cross(n, down)], 1) @ np.stack([n_w, v_w, np.cross(n_w, v_w)], 1).T
    position = grip - R @ (c + 0.003 * h.thumb_direction)
    names = list(h.joint_names)
    q_to, q_pre = q.copy(), q.copy()
    fore = [names.index(f"fore_{j}") for j in ("ABD", "IN", "OUT", "TIP")]
    for f in support:
        idx = [names.index(f"{f}_{j}") for j in ("ABD", "IN", "OUT", "TIP")]
        q_to[idx] = np.clip(q[fore] + [0.0, 0.3, 0.4, 0.4], h.lower[idx], h.upper[idx])
        q_pre[idx] = np.clip(q[fore] - [0.0, 0.5, 0.0, 0.0], h.lower[idx], h.upper[idx])
    for f, opening in (("thumb", 0.03), ("fore", 0.3)):
        i = names.index(f"{f}_IN")
        q_pre[i] = max(h.lower[i], q[i] - opening)
    return GraspPlan(
        position=position,
        R=R,
        q_pre=q_pre,
        q_to=q_to,
        fingers=("thumb", "fore", *support),
        direction=down,
        notes=(
            f"thumb tip outside, {'+'.join(('fore', *support))} inside {what} "
            f"({th * 1000:.1f} mm thick)"
        ),
    )


def _wall(s: Setup, depth: float, azimuth: float = 0.0, from_bottom: bool = False):
    """A revolved vessel's wall ``depth`` m below its rim (or above its base), on the side at
    ``azimuth`` rad (object frame, from +x): (world mid-wall point (3,), outward radial
    direction (3,), wall thickness m), from the mesh's horizontal cross-section there."""
    lo, hi = (float(z) for z in s.obj.mesh.bounds[:, 2])
    z = lo + depth / s.scene.scale if from_bottom else hi - depth / s.scene.scale
    ring = s.obj.mesh.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0]).vertices
    d_obj = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    # Only the section's points towards the azimuth: a cup's handle elsewhere is not its wall.
    r = np.hypot(ring[:, 0], ring[:, 1])
    ring, r = (
        ring[ring[:, :2] @ d_obj[:2] > np.cos(np.radians(15.0)) * r],
        r[ring[:, :2] @ d_obj[:2] > np.cos(np.radians(15.0)) * r],
    )
    r_out = float(r.max())
    r_in = float(r[r > 0.5 * r_out].min())
    mid = d_obj * 0.5 * (r_in + r_out) + np.array([0.0, 0.0, z])
    return _to_world(s, mid), s.R_obj @ d_obj, s.scene.scale * (r_out - r_in)


def _vessel_pinch(s, depth, tilt_deg, support, what, from_bottom=False) -> GraspPlan:
    """:func:`_plate_pinch` of a revolved vessel's wall (see :func:`_wall`)."""
    # The side where the wall is thinnest: away from a handle or spout.
    walls = [_wall(s, depth, a, from_bottom) for a in np.radians(np.arange(0.0, 360.0, 45.0))]
    centre, out, th = min(walls, key=lambda w: w[2])
    return _plate_pinch(s, centre, out, th, support, what, np.radians(tilt_deg))


_FOUR = ("fore", "middle", "ring", "little")


def rim(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Rim: from above over a cup's rim: palm down, the fingers reach over the rim into the
    cup, the forefinger's pad pinching its wall (12 mm below the rim) against the thumb's tip
    outside; middle, ring and little finger curl down inside the cup against the wall as
    far as they reach."""
    return _vessel_pinch(s, depth, tilt, _FOUR[1:], "a cup's rim wall, from above")


def rim_side(s: Setup, depth: float = 0.015, tilt: float = 50.0) -> GraspPlan:
    """Rim side: a bowl's rim from the side: the thumb-forefinger pinch of its wall 15 mm
    below the rim, with the hand rolled 50 degrees about the pinch line so it comes along the
    rim from the side (the fingers point diagonally down the wall); middle and ring finger
    press the wall from inside beside the forefinger (little finger curled)."""
    return _vessel_pinch(s, depth, tilt, ("middle", "ring"), "a bowl's rim wall, from the side")


def pinch(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Pinch: thumb and forefinger alone pinch a thin part: a teacup's wall 12 mm under its
    rim (on the side away from its handle), from above, the forefinger's distal pad inside,
    the opposable thumb's tip outside; the other three fingers stay curled out of the way."""
    return _vessel_pinch(s, depth, tilt, (), "a thin wall")


def pinch_support(s: Setup, depth: float = 0.012, tilt: float = 0.0) -> GraspPlan:
    """Pinch support: a pinch with a supporting finger: the forefinger's pad and the thumb's
    tip pinch a teacup's thin wall under its rim, from above, and the middle finger beside
    the forefinger presses the wall too, backing the pinch up; ring and little finger
    curled."""
    return _vessel_pinch(s, depth, tilt, ("middle",), "a thin wall, supported")


def power_tube(s: Setup) -> GraspPlan:
    """Power tube: all fingers wrap a thin upright tube: the top of a spatula's handle in its
    stand, gripped like a stick (palm facing the handle, fingers curling round it in
    horizontal planes, the opposable thumb closing on it from the other side); the handle's
    thickness sets the radius."""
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


def tripod(s: Setup, depth: float = 0.02, clearance: float = 0.004) -> GraspPlan:
    """Tripod: thumb, forefinger and middle finger close round the top of a salt shaker (its
    cap) from above, the palm down just over it; ring and little finger stay curled. The
    cap's centre, ``depth`` m below the top, sits between the forefinger and middle finger
    (which curl down on its far side) and the opposable thumb, open under the palm's base
    ``clearance`` m from the cap, which swings up onto its near side."""
    h = s.hand
    n = -_Z
    R = rotation_from_axes(h, n, s.R_obj[:, 0])
    fore_y = link_point(h, h.lower, "fore_proximal")[1]
    middle_y = link_point(h, h.lower, "middle_proximal")[1]
    thumb = _finger_points(h, finger_config(h, "open"), "thumb")
    radius = 0.5 * float(max(s.size[0], s.size[1]))
    z_c = float(thumb[:, 2].max()) + clearance + radius
    centre_w = np.array([0.015 + 0.008 + depth, 0.5 * (fore_y + middle_y), z_c])
    centre = np.r_[s.bounds.mean(0)[:2], s.bounds[1, 2] - depth]
    three = ("thumb", "fore", "middle")
    return GraspPlan(
        position=wrist_position(R, centre_w, centre),
        R=R,
        q_pre=finger_config(
            h,
            "fist",
            thumb=tuple(h.lower[:4]),
            fore=(0.0, 0.2, 0.1, 0.1),
            middle=(0.0, 0.2, 0.1, 0.1),
        ),  # fmt: skip
        q_to=finger_config(h, "fist"),
        fingers=three,
        direction=n,
        notes=f"three-finger grasp of a {radius * 2000:.0f} mm wide top from above",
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


_THUMB_HOOK = (0.0, 1.15, 0.9, 0.9)
"""Thumb pre-shape (ABD, IN, OUT, TIP) rad for a palm-down wrap: hooked under the palm's base,
short of the table and clear of a bar across the palm; closing swings it onto the bar."""


def power_edge(s: Setup, gap: float = 0.01) -> GraspPlan:
    """Power edge: a power grasp of an object's edge: a frying pan's handle, gripped from
    above 60 mm out from the pan, the palm on the handle and the four fingers wrapping round
    its side and under it, the opposable thumb hooked under the palm's base closing on it
    from the other side. The thumb's hook hangs below the handle, so the hand does not come
    down onto it: it starts with its straight fingers ``gap`` m over the handle and slides
    along the finger direction until the handle lies across the palm."""
    h = s.hand
    c, along, rh = _pan_handle(s, 0.06)
    n = -unit(_Z - along * (along @ _Z))
    R = rotation_from_axes(h, n, np.cross(_Z, along))
    grip = np.array([0.015 + rh + gap, 0.0, 0.075])
    return GraspPlan(
        position=wrist_position(R, grip, c),
        R=R,
        q_pre=finger_config(h, "open", thumb=_THUMB_HOOK),
        q_to=finger_config(h, "fist"),
        fingers=("thumb", *_FOUR),
        direction=R[:, 2],
        notes=f"wrap of a pan handle (radius {rh * 1000:.0f} mm) 60 mm out from the pan",
    )


def pinch_bottom(s: Setup, clearance: float = 0.008, margin: float = 0.006) -> GraspPlan:
    """Pinch bottom: thumb, forefinger and middle finger pinch a bowl's wall as low down as the
    hand allows: palm down over the rim, the fingertips inside, the thumb's tip outside, and
    the pinch point lowered until the thumb (which reaches furthest down) is ``clearance`` m
    above the table, or until the palm and curled fingers come within ``margin`` of the rim."""
    h = s.hand
    _, _, th = _wall(s, 0.5 * float(s.size[2]))
    q, c, _, v_w = pinch_config(h, th)
    below = {f: (_finger_points(h, q, f) - c) @ v_w for f in ("thumb", "ring", "little")}
    pts = link_points(h)[0]  # the palm
    below["palm"] = (pts - c) @ v_w
    top = float(s.bounds[1, 2])
    z_grip = max(
        clearance + float(below["thumb"].max()),
        top + margin + max(float(below[f].max()) for f in ("ring", "little", "palm")),
    )
    plan = _vessel_pinch(s, top - z_grip, 0.0, ("middle",), "a bowl's lower wall")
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
    the opposable thumb closes on the bar from below the palm's base."""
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
