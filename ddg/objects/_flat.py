"""Procedural generators of the flat and boxy classes: utensils, scissors, box, dustpan.

Utensils (fork, spoon, knife, spatula) and scissors are built standing: length along +z with
the working end (tines, bowl, blade, scissor blades) at the bottom, width along x, thickness
along y, because they are placed head-down in a stand (:mod:`ddg.objects._stand`) with their
handle (scissors: finger loops) up to be grasped, following the paper's "long/thin objects such
as kitchen utensils are placed vertically in a short, heavy stand" (section "Features and
Constraints of the Virtual Environment"). Outlines are shapely polygons extruded to the
thickness; parts are joined by manifold unions.
"""

from __future__ import annotations

import numpy as np
import trimesh
from shapely.geometry import LineString, Point, Polygon, box
from shapely.ops import unary_union

from ddg.objects import _prims as P


def make_fork(rng: np.random.Generator) -> trimesh.Trimesh:
    """Table fork: 3 or 4 round-tipped tines, a tapering head and neck, a widening handle.

    Length 0.16-0.21 m, head 20-28 mm wide, tines 30-45 mm, thickness 2.5-4 mm.
    """
    L, n = rng.uniform(0.16, 0.21), int(rng.integers(3, 5))
    Lt, wh = rng.uniform(0.03, 0.045), rng.uniform(0.02, 0.028)
    tw = wh / (n * rng.uniform(1.5, 1.9))
    hl, wn = rng.uniform(0.015, 0.025), rng.uniform(0.006, 0.009)
    wt, T = rng.uniform(0.014, 0.024), rng.uniform(0.0025, 0.004)
    xs = np.linspace(-wh / 2 + tw / 2, wh / 2 - tw / 2, n)
    tines = [LineString([(x, tw / 2), (x, Lt + 0.002)]).buffer(tw / 2, quad_segs=4) for x in xs]
    zn = Lt + hl
    head = Polygon([(-wh / 2, Lt), (wh / 2, Lt), (wn / 2, zn), (-wn / 2, zn)])
    base = box(-wh / 2, Lt - 0.001, wh / 2, Lt + 0.004).buffer(0.001, quad_segs=2)
    zt = L - wt / 2
    handle = Polygon([(-wn / 2, zn - 0.001), (wn / 2, zn - 0.001), (wt / 2, zt), (-wt / 2, zt)])
    top = Point(0.0, zt).buffer(wt / 2, quad_segs=8)
    outline = unary_union([*tines, head, base, handle, top]).simplify(1e-4)
    return P.extrude_xz(outline, T)


def make_spoon(rng: np.random.Generator) -> trimesh.Trimesh:
    """Spoon: a half-ellipsoid bowl shell (2 mm) and a flat handle widening to a rounded end.

    Length 0.15-0.21 m, bowl 45-65 mm long, 30-45 mm wide, 6-10 mm deep; handle 2.5-4 mm thick.
    """
    L, Lb = rng.uniform(0.15, 0.21), rng.uniform(0.045, 0.065)
    wb, d, t = rng.uniform(0.03, 0.045), rng.uniform(0.006, 0.01), 0.002
    wn, wt = rng.uniform(0.005, 0.008), rng.uniform(0.012, 0.022)
    T = rng.uniform(0.0025, 0.004)
    outer = P.ellipsoid(wb / 2, d, Lb / 2)
    inner = P.ellipsoid(wb / 2 - t, d - t, Lb / 2 - t)
    cut = trimesh.creation.box(extents=[1.0, 1.0, 1.0])
    cut.apply_translation([0.0, 0.5, 0.0])
    bowl = P.difference(outer, [inner, cut])
    bowl.apply_translation([0.0, 0.0, Lb / 2])
    z0, zt = Lb * 0.9, L - wt / 2
    outline = unary_union(
        [
            Polygon([(-wn / 2, z0), (wn / 2, z0), (wt / 2, zt), (-wt / 2, zt)]),
            Point(0.0, zt).buffer(wt / 2, quad_segs=8),
            Point(0.0, Lb - 0.004)
            .buffer(0.006, quad_segs=4)
            .intersection(box(-1, Lb - 0.006, 1, 1)),
        ]
    )
    handle = P.extrude_xz(outline, T)
    handle.apply_translation([0.0, -T / 2 + 0.0005, 0.0])
    return P.union([bowl, handle])


def make_knife(rng: np.random.Generator) -> trimesh.Trimesh:
    """Table/kitchen knife: pointed blade (2-3 mm) with a curved edge, a thick rounded handle.

    Length 0.18-0.26 m, blade 50-60 % of it and 16-30 mm wide, handle 10-16 mm thick.
    """
    L = rng.uniform(0.18, 0.26)
    Lb, wb = L * rng.uniform(0.5, 0.6), rng.uniform(0.016, 0.03)
    Tb, wh, Th = rng.uniform(0.002, 0.003), rng.uniform(0.016, 0.024), rng.uniform(0.01, 0.016)
    phi = np.linspace(0.0, np.pi / 2, 10)
    zc = Lb * rng.uniform(0.3, 0.45)
    # curved edge from the tip (bottom, near the spine) up to the straight part of the edge
    tip_x = -wb / 2 + 0.15 * wb
    edge = np.c_[tip_x + (wb / 2 - tip_x) * np.sin(phi), zc * (1.0 - np.cos(phi))]
    blade = Polygon(
        [(-wb / 2, Lb + 0.006), (-wb / 2, 0.25 * zc), *map(tuple, edge), (wb / 2, Lb + 0.006)]
    )
    x0 = -wb / 2 - 0.001
    handle_2d = P.rounded_rect(x0, Lb, x0 + wh, L, rng.uniform(0.003, 0.007))
    handle = P.extrude_xz(handle_2d, Th)
    return P.union([P.extrude_xz(blade, Tb), handle])


def make_spatula(rng: np.random.Generator) -> trimesh.Trimesh:
    """Spatula/turner: wide flat blade (optionally slotted), tapering neck, thick flat handle.

    Length 0.25-0.32 m, blade 55-85 mm wide and 60-95 mm long, 2.5-3.5 mm thick; handle 7-12 mm.
    """
    L, W, Lb = rng.uniform(0.25, 0.32), rng.uniform(0.055, 0.085), rng.uniform(0.06, 0.095)
    Tb, wh, Th = rng.uniform(0.0025, 0.0035), rng.uniform(0.016, 0.026), rng.uniform(0.007, 0.012)
    ln = rng.uniform(0.03, 0.05)
    blade = P.rounded_rect(-W / 2, 0.0, W / 2, Lb, rng.uniform(0.006, 0.014))
    if rng.uniform() < 0.5:
        k = int(rng.integers(3, 5))
        xs = np.linspace(-W / 2, W / 2, k + 2)[1:-1]
        sw = min(0.006, 0.5 * W / (k + 1))
        slots = [LineString([(x, 0.015), (x, Lb - 0.012)]).buffer(sw / 2) for x in xs]
        blade = blade.difference(unary_union(slots))
    neck = Polygon(
        [(-0.4 * W, Lb - 0.002), (0.4 * W, Lb - 0.002), (wh / 2, Lb + ln), (-wh / 2, Lb + ln)]
    )
    thin = P.extrude_xz(unary_union([blade, neck]), Tb)
    handle = P.extrude_xz(P.rounded_rect(-wh / 2, Lb + ln - 0.01, wh / 2, L, wh * 0.45), Th)
    return P.union([thin, handle])


def make_scissors(rng: np.random.Generator) -> trimesh.Trimesh:
    """Scissors, closed: two overlapping pointed blades, a pivot screw, shanks and two finger loops.

    Blades 60-100 mm, loops of inner radius 9-14 mm (one larger), oval by up to 40 %, 7 mm rings.
    Standing blades down (see :data:`ddg.objects.STAND_CLASSES` for why they stand).
    """
    Lbl, wb = rng.uniform(0.06, 0.1), rng.uniform(0.012, 0.018)
    tb = 0.0025
    parts = []
    for side, (y0, y1) in ((1.0, (-tb, 0.0005)), (-1.0, (-0.0005, tb))):
        outline = Polygon(
            [
                (-side * wb / 2, Lbl + 0.01),
                (side * wb / 2, Lbl + 0.01),
                (side * 0.1 * wb, 0.0),
                (-side * 0.2 * wb, 0.004),
            ]
        )
        b = P.extrude_xz(outline, y1 - y0)
        b.apply_translation([0.0, 0.5 * (y0 + y1), 0.0])
        parts.append(b)
    pivot = trimesh.creation.cylinder(radius=0.0045, height=0.008, sections=20)
    pivot.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0]))
    pivot.apply_translation([0.0, 0.0, Lbl])
    parts.append(pivot)
    r_ring, shank = 0.0035, rng.uniform(0.012, 0.025)
    radii = np.sort(rng.uniform(0.009, 0.014, size=2))[::-1]
    for side, Ri in zip((1.0, -1.0), radii, strict=True):
        sz = rng.uniform(1.0, 1.4)
        Rm = Ri + r_ring
        cx = side * (Rm + rng.uniform(0.0, 0.004))
        cz = Lbl + shank + Rm * sz
        ring = trimesh.creation.torus(Rm, r_ring, major_sections=40, minor_sections=12)
        ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0]))
        ring.apply_scale([1.0, 1.0, sz])
        ring.apply_translation([cx, 0.0, cz])
        parts.append(ring)
        x_end = cx - side * 0.3 * Rm
        path = np.array(
            [
                [side * 0.002, 0.0, Lbl],
                [x_end * 0.5, 0.0, Lbl + 0.6 * shank],
                [x_end, 0.0, cz - Rm * sz * 0.9],
            ]
        )
        parts.append(P.tube(path, (r_ring, r_ring), segments=12))
    return P.union(parts)


def make_box(rng: np.random.Generator) -> trimesh.Trimesh:
    """Cardboard/food box: a cuboid 40-120 x 30-100 x 50-200 mm (one side always grippable)."""
    e = [rng.uniform(0.04, 0.12), rng.uniform(0.03, 0.1), rng.uniform(0.05, 0.2)]
    return trimesh.creation.box(extents=e)


def make_dustpan(rng: np.random.Generator) -> trimesh.Trimesh:
    """Dustpan: flat base, back wall, sloped side walls, and a handle rising from the back wall.

    Scoop 0.18-0.26 m wide, 0.15-0.21 m deep, back wall 40-80 mm, walls 4 mm; handle 0.1-0.16 m
    long, 20-28 mm thick, raised 15-40 degrees. It is grasped by the handle.
    """
    W, D, hb, t = rng.uniform(0.18, 0.26), rng.uniform(0.15, 0.21), rng.uniform(0.04, 0.08), 0.004
    base = trimesh.creation.box(extents=[W, D, t])
    base.apply_translation([0.0, 0.0, t / 2])
    back = trimesh.creation.box(extents=[W, t, hb])
    back.apply_translation([0.0, -D / 2 + t / 2, hb / 2])
    hf = rng.uniform(0.008, 0.015)
    side_2d = Polygon([(-D / 2, 0.0), (D / 2, 0.0), (D / 2, hf), (-D / 2, hb)])
    sides = []
    for sx in (-1.0, 1.0):
        s = trimesh.creation.extrude_polygon(side_2d, t)
        # polygon (u, v) -> (x, y) = (y-depth, z-height), extrusion along x
        s.apply_transform(np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float))
        s.apply_translation([sx * (W / 2 - t / 2) - t / 2, 0.0, 0.0])
        sides.append(s)
    Lh, rh = rng.uniform(0.1, 0.16), rng.uniform(0.01, 0.014)
    a = np.deg2rad(rng.uniform(15.0, 40.0))
    z0 = hb * rng.uniform(0.45, 0.7)
    s = np.linspace(0.0, 1.0, 6)[:, None]
    path = np.hstack(
        [0.0 * s, -D / 2 + 0.01 - s * (Lh + 0.01) * np.cos(a), z0 + s * (Lh + 0.01) * np.sin(a)]
    )
    handle = P.tube(path, rh)
    return P.union([base, back, *sides, handle])
