"""The short, heavy stand that holds long thin objects upright (paper: kitchen utensils).

Paper, section "Features and Constraints of the Virtual Environment": "Long/thin objects such as
kitchen utensils are placed vertically in a short, heavy stand in order to make them graspable
without touching the table." Here the stand is a *static fixture* (never grasped, never moved):
a block with a rectangular socket sized to the utensil's lower end plus a small clearance. The
utensil is the free, graspable body; it rests on the socket floor, head down, handle up. The
stand comes as one watertight mesh and as five boxes (floor slab and four walls) that are its
exact convex decomposition, all in the object frame (stand bottom at z = 0, socket centred on
the z axis).
"""

from __future__ import annotations

import numpy as np
import trimesh

from ddg.objects import _prims as P

CLEARANCE_M = 0.002
"""Gap (m) between the utensil's lower end and each socket wall."""


def _box(cx: float, cy: float, z0: float, ex: float, ey: float, ez: float) -> trimesh.Trimesh:
    b = trimesh.creation.box(extents=[ex, ey, ez])
    b.apply_translation([cx, cy, z0 + ez / 2])
    return b


def place_in_stand(utensil: trimesh.Trimesh, rng: np.random.Generator):
    """Build a stand for an upright ``utensil`` (bottom at z = 0) and seat the utensil in it.

    Socket depth 25-35 mm, walls 12-20 mm, floor 8-12 mm; the block is at least 60 x 45 mm so
    it reads as a stable base. Returns ``(utensil_in_stand, stand_mesh, stand_parts)``: the
    utensil moved so its socket cross-section is centred on the z axis and its lower end rests
    on the socket floor, the stand mesh, and its 5 convex boxes.
    """
    depth, wall, floor = (
        rng.uniform(0.025, 0.035),
        rng.uniform(0.012, 0.02),
        rng.uniform(0.008, 0.012),
    )
    lower = trimesh.intersections.slice_mesh_plane(
        utensil, plane_normal=[0.0, 0.0, -1.0], plane_origin=[0.0, 0.0, depth + 0.002], cap=False
    )
    lo, hi = lower.bounds[0, :2], lower.bounds[1, :2]
    centre = 0.5 * (lo + hi)
    sx, sy = (hi - lo) + 2.0 * CLEARANCE_M
    ox, oy = max(sx + 2 * wall, 0.06), max(sy + 2 * wall, 0.045)
    wx, wy = 0.5 * (ox - sx), 0.5 * (oy - sy)
    seated = utensil.copy()
    seated.apply_translation([-centre[0], -centre[1], floor])
    H = floor + depth
    block = _box(0.0, 0.0, 0.0, ox, oy, H)
    socket = _box(0.0, 0.0, floor, sx, sy, depth + 0.01)
    stand = P.difference(block, socket)
    parts = (
        _box(0.0, 0.0, 0.0, ox, oy, floor),
        _box(0.0, 0.5 * (sy + wy), floor, ox, wy, depth),
        _box(0.0, -0.5 * (sy + wy), floor, ox, wy, depth),
        _box(0.5 * (sx + wx), 0.0, floor, wx, sy, depth),
        _box(-0.5 * (sx + wx), 0.0, floor, wx, sy, depth),
    )
    return seated, stand, parts
