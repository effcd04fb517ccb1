"""Procedural generators of the revolved classes: open vessels, closed containers, funnel, ball.

Each ``make_<cls>(rng)`` draws its parameters uniformly from the class ranges (metres) and
returns a watertight mesh, roughly upright; :func:`ddg.objects.generate` puts it into the
canonical frame. Open vessels (bowl, cup, mug, teacup, jug, pan, plate, funnel) are hollow with a
real wall thickness: their wall is a buffered centre line revolved about z
(:mod:`ddg.objects._prims`). Handles are swept tubes joined by a manifold union of the filled
body, after which the cavity is cut out, so no handle end pokes into the cavity. Sizes follow
real kitchenware that a DLR-II-like hand (about 0.15 m maximum aperture) can grasp, as the paper
requires in "Features and Constraints of the Virtual Environment" (teapots and jugs, larger than
the aperture, by their handles).
"""

from __future__ import annotations

import numpy as np
import trimesh
from shapely.geometry import Point, Polygon, box

from ddg.objects import _prims as P


def _vessel(centerline, t, handles=(), extra_2d=(), lip=None) -> trimesh.Trimesh:
    """Hollow revolved vessel from its wall centre line (r, z), wall ``t`` (m), optional handles.

    ``extra_2d`` are (r, z) polygons (feet, beads) merged into the wall section; ``lip`` is
    ``(amount, z0, z1)`` for :func:`~ddg.objects._prims.yaw_bend` (a pouring lip towards +x).
    """
    filled = P.filled_section(centerline, t)
    cavity = P.cavity_section(centerline, t)
    for e in extra_2d:
        filled = filled.union(P.half(e))
    if not handles and lip is None:
        return P.revolve_section(P.half(filled.difference(cavity)))
    body = P.revolve_section(filled)
    hole = P.revolve_section(cavity)
    if lip is not None:
        body, hole = P.yaw_bend(body, *lip), P.yaw_bend(hole, *lip)
    return P.difference(P.union([body, *handles]), hole)


def _loop_handle(x_attach, z1, z2, reach, radius, side=1.0, inset=0.45, n=28):
    """A D-shaped handle in the xz plane joining the wall at heights z1 < z2 (m).

    ``reach`` is how far it stands out from ``x_attach`` (m), ``side`` +1 for +x, -1 for -x; the
    ends curve back ``inset`` radians past vertical so they end inside the wall.
    """
    zc, b = 0.5 * (z1 + z2), 0.5 * (z2 - z1)
    path = P.arc_path((0.0, zc), (reach, b), (-np.pi / 2 - inset, np.pi / 2 + inset), n)
    path[:, 0] = side * (x_attach + path[:, 0])
    return P.tube(path, radius)


def _lerp_r(centerline, z):
    """Wall radius (m) of a centre line at height ``z`` (m), by linear interpolation."""
    c = np.asarray(centerline)
    return float(np.interp(z, c[1:, 1], c[1:, 0]))


def _quarter(r0, z0, r1, z1, n=10, p=1.0):
    """(n, 2) wall from (r0, z0) to (r1, z1): leaves horizontally, arrives vertically (a bowl)."""
    phi = np.linspace(0.0, np.pi / 2, n)
    return np.c_[r0 + (r1 - r0) * np.sin(phi) ** p, z0 + (z1 - z0) * (1.0 - np.cos(phi))]


def make_bottle(rng: np.random.Generator) -> trimesh.Trimesh:
    """Closed bottle: cylindrical body, optional grip waist, shoulder curve, neck and screw cap.

    Height 0.16-0.28 m, body radius 0.028-0.042 m, neck radius 0.011-0.016 m. Solid (the
    point cloud and the grasp only see the outside; mass comes from the class table).
    """
    R, H = rng.uniform(0.028, 0.042), rng.uniform(0.16, 0.28)
    rn = rng.uniform(0.011, 0.016)
    zs, zn = H * rng.uniform(0.55, 0.7), H * rng.uniform(0.78, 0.86)
    cap_h, cap_r = rng.uniform(0.012, 0.02), rn + rng.uniform(0.0015, 0.003)
    waist = rng.uniform(0.003, 0.007) if rng.uniform() < 0.5 else 0.0
    zw = H * rng.uniform(0.3, 0.42)
    body_z = np.linspace(0.006, zs, 12)
    body_r = R - waist * np.exp(-(((body_z - zw) / (0.12 * H)) ** 2))
    s = np.linspace(0.0, 1.0, 10)
    sh_r = rn + (R - rn) * 0.5 * (1.0 + np.cos(np.pi * s))
    sh_z = zs + (zn - zs) * s
    pts = [(0.0, 0.0), (R - 0.006, 0.0), *zip(body_r, body_z, strict=True)]
    pts += list(zip(sh_r[1:], sh_z[1:], strict=True))
    zc = H - cap_h
    pts += [(rn, zc - 0.003), (cap_r, zc), (cap_r, H - 0.0015), (cap_r - 0.0015, H), (0.0, H)]
    return P.revolve_section(Polygon(pts))


def make_can(rng: np.random.Generator) -> trimesh.Trimesh:
    """Closed food/drink can: cylinder with a chamfered base and a rolled top rim.

    Radius 0.026-0.045 m, height 0.075-0.16 m. Solid.
    """
    R, H = rng.uniform(0.026, 0.045), rng.uniform(0.075, 0.16)
    c = rng.uniform(0.004, 0.008)
    pts = [(0.0, 0.0), (R - c, 0.0), (R, c), (R, H - 0.006), (R - 0.002, H - 0.003)]
    pts += [(R - 0.0015, H), (R - 0.004, H), (R - 0.005, H - 0.003), (0.0, H - 0.003)]
    return P.revolve_section(Polygon(pts))


def make_shaker(rng: np.random.Generator) -> trimesh.Trimesh:
    """Salt/pepper shaker: cylindrical, tapered or waisted body with a wider domed cap.

    Body radius 0.018-0.028 m, total height about 0.075-0.125 m. Solid.
    """
    R, Hb = rng.uniform(0.018, 0.028), rng.uniform(0.06, 0.1)
    ch, cr = rng.uniform(0.015, 0.025), R + rng.uniform(0.001, 0.003)
    kind = rng.integers(3)
    z = np.linspace(0.004, Hb, 10)
    if kind == 0:
        r = np.full_like(z, R)
    elif kind == 1:
        r = R * (1.0 - rng.uniform(0.1, 0.25) * z / Hb)
    else:
        r = R * (1.0 - rng.uniform(0.08, 0.18) * np.sin(np.pi * z / Hb))
    dome = rng.uniform(0.3, 0.8) * ch
    phi = np.linspace(0.0, np.pi / 2, 8)
    top_r = cr * np.cos(phi)
    top_z = Hb + ch - dome + dome * np.sin(phi)
    pts = [(0.0, 0.0), (R - 0.004, 0.0), *zip(r, z, strict=True), (cr, Hb), (cr, Hb + ch - dome)]
    pts += list(zip(top_r[1:-1], top_z[1:-1], strict=True)) + [(0.0, Hb + ch)]
    return P.revolve_section(Polygon(pts))


def make_cup(rng: np.random.Generator) -> trimesh.Trimesh:
    """Handle-less drinking cup or tumbler: tapered hollow wall 2-4 mm, optional rolled rim bead.

    Base radius 0.022-0.032 m, mouth 1.05-1.45 x wider, height 0.07-0.14 m.
    """
    Rb, H = rng.uniform(0.022, 0.032), rng.uniform(0.07, 0.14)
    Rt, t = Rb * rng.uniform(1.05, 1.45), rng.uniform(0.002, 0.004)
    cl = np.array([(0.0, t / 2), (Rb - 0.004, t / 2), (Rb, t / 2 + 0.004), (Rt, H - t / 2)])
    extra = [Point(Rt, H - t).buffer(t * 0.9, quad_segs=3)] if rng.uniform() < 0.5 else []
    return _vessel(cl, t, extra_2d=extra)


def make_mug(rng: np.random.Generator) -> trimesh.Trimesh:
    """Mug: thick-walled (4-6 mm) hollow cylinder, slightly tapered, with a D-shaped loop handle.

    Radius 0.036-0.046 m, height 0.08-0.11 m, handle reach 0.022-0.034 m.
    """
    R, H = rng.uniform(0.036, 0.046), rng.uniform(0.08, 0.11)
    t = rng.uniform(0.004, 0.006)
    Rb = R * rng.uniform(0.85, 1.0)
    cl = np.array([(0.0, t / 2), (Rb - 0.006, t / 2), (Rb, t / 2 + 0.006), (R, H - t / 2)])
    z1, z2 = H * rng.uniform(0.15, 0.3), H * rng.uniform(0.72, 0.85)
    xa = min(_lerp_r(cl, z1), _lerp_r(cl, z2))
    handle = _loop_handle(xa, z1, z2, rng.uniform(0.022, 0.034), rng.uniform(0.0045, 0.006))
    return _vessel(cl, t, handles=[handle])


def make_teacup(rng: np.random.Generator) -> trimesh.Trimesh:
    """Teacup: flared, thin (3-4 mm) bowl-like cup on a foot ring, with a small loop handle.

    Mouth radius 0.038-0.05 m, height 0.05-0.075 m, foot 4-7 mm high.
    """
    Rt, H = rng.uniform(0.038, 0.05), rng.uniform(0.05, 0.075)
    t, hf = rng.uniform(0.003, 0.004), rng.uniform(0.004, 0.007)
    Rb = Rt * rng.uniform(0.45, 0.6)
    wall = _quarter(Rb, hf + t / 2, Rt, H - t / 2, n=10, p=rng.uniform(0.7, 1.0))
    cl = np.vstack([[(0.0, hf + t / 2)], wall])
    Rf = Rb * rng.uniform(0.8, 0.95)
    foot = box(Rf - 0.004, 0.0, Rf, hf + t)
    z1, z2 = H * rng.uniform(0.3, 0.45), H * rng.uniform(0.75, 0.88)
    xa = min(_lerp_r(cl, z1), _lerp_r(cl, z2))
    handle = _loop_handle(
        xa, z1, z2, rng.uniform(0.014, 0.022), rng.uniform(0.0035, 0.0045), inset=0.7
    )
    return _vessel(cl, t, handles=[handle], extra_2d=[foot])


def make_bowl(rng: np.random.Generator) -> trimesh.Trimesh:
    """Bowl: round hollow wall (3-6 mm) rising from a flat base, on a foot ring.

    Mouth radius 0.05-0.095 m, height 0.04-0.08 m.
    """
    Rt, H = rng.uniform(0.05, 0.095), rng.uniform(0.04, 0.08)
    t, hf = rng.uniform(0.003, 0.006), rng.uniform(0.003, 0.007)
    Rb = Rt * rng.uniform(0.35, 0.55)
    wall = _quarter(Rb, hf + t / 2, Rt, H - t / 2, n=12, p=rng.uniform(0.6, 1.0))
    cl = np.vstack([[(0.0, hf + t / 2)], wall])
    Rf = Rb * rng.uniform(0.85, 1.0)
    foot = box(Rf - 0.005, 0.0, Rf, hf + t)
    return _vessel(cl, t, extra_2d=[foot])


def make_plate(rng: np.random.Generator) -> trimesh.Trimesh:
    """Plate: shallow dish, a flat well, a sloped rim 12-25 mm high and a foot ring.

    Radius 0.07-0.12 m, wall 3-5 mm.
    """
    R, h = rng.uniform(0.07, 0.12), rng.uniform(0.012, 0.025)
    t, hf = rng.uniform(0.003, 0.005), rng.uniform(0.002, 0.004)
    Rw = R * rng.uniform(0.55, 0.72)
    z0 = hf + t / 2
    cl = np.array(
        [(0.0, z0), (Rw, z0), (Rw + 0.35 * (R - Rw), z0 + 0.7 * (h - z0)), (R, h - t / 2)]
    )
    Rf = Rw * rng.uniform(0.7, 0.9)
    foot = box(Rf - 0.004, 0.0, Rf, z0 + t / 2)
    return _vessel(cl, t, extra_2d=[foot])


def make_pan(rng: np.random.Generator) -> trimesh.Trimesh:
    """Frying pan: shallow hollow body with a thick base and a long, slightly raised handle.

    Mouth radius 0.07-0.11 m, depth 0.035-0.06 m, handle 0.12-0.2 m long, 16-22 mm thick.
    """
    Rt, H = rng.uniform(0.07, 0.11), rng.uniform(0.035, 0.06)
    t = rng.uniform(0.003, 0.005)
    Rb = Rt * rng.uniform(0.75, 0.88)
    cl = np.array([(0.0, t / 2), (Rb - 0.01, t / 2), (Rb, t / 2 + 0.008), (Rt, H - t / 2)])
    L, rh = rng.uniform(0.12, 0.2), rng.uniform(0.008, 0.011)
    a = np.deg2rad(rng.uniform(8.0, 25.0))
    z0 = H * 0.65
    x0 = _lerp_r(cl, z0) - 0.012
    s = np.linspace(0.0, 1.0, 8)[:, None]
    path = np.hstack([x0 + s * L * np.cos(a), 0.0 * s, z0 + s * L * np.sin(a)])
    return _vessel(cl, t, handles=[P.tube(path, rh)])


def make_jug(rng: np.random.Generator) -> trimesh.Trimesh:
    """Jug: bellied hollow body (3-5 mm wall), narrower neck, pouring lip (+x), handle (-x).

    Belly radius 0.045-0.065 m, height 0.13-0.22 m, handle reach 0.03-0.042 m.
    """
    R, H = rng.uniform(0.045, 0.065), rng.uniform(0.13, 0.22)
    t = rng.uniform(0.003, 0.005)
    Rb, Rn = R * rng.uniform(0.75, 0.9), R * rng.uniform(0.7, 0.85)
    Rt = Rn * rng.uniform(1.0, 1.12)
    zb, zn = H * rng.uniform(0.3, 0.45), H * rng.uniform(0.78, 0.88)
    cl = np.array(
        [(0.0, t / 2), (Rb - 0.008, t / 2), (Rb, t / 2 + 0.008), (R, zb), (Rn, zn), (Rt, H - t / 2)]
    )
    z1, z2 = H * rng.uniform(0.25, 0.35), H * rng.uniform(0.8, 0.88)
    xa = min(_lerp_r(cl, z1), _lerp_r(cl, z2))
    handle = _loop_handle(
        xa, z1, z2, rng.uniform(0.03, 0.042), rng.uniform(0.006, 0.008), side=-1.0
    )
    lip = (rng.uniform(0.012, 0.02), zn, H)
    return _vessel(cl, t, handles=[handle], lip=lip)


def make_teapot(rng: np.random.Generator) -> trimesh.Trimesh:
    """Teapot: squat round closed body with lid and knob, a tapered spout (+x), a handle (-x).

    Body radius 0.06-0.085 m, body height 0.09-0.13 m, spout 0.06-0.09 m at 35-55 degrees.
    Solid body (closed by its lid).
    """
    R, Hb = rng.uniform(0.06, 0.085), rng.uniform(0.09, 0.13)
    f0 = np.arcsin(rng.uniform(0.55, 0.7))
    rl = R * rng.uniform(0.4, 0.55)
    f1 = np.pi - np.arcsin(rl / R)
    phi = np.linspace(f0, f1, 14)
    zoff = -0.5 * Hb * (1.0 - np.cos(f0))
    body = np.c_[R * np.sin(phi), zoff + 0.5 * Hb * (1.0 - np.cos(phi))]
    ztop = body[-1, 1]
    kh, kr = rng.uniform(0.008, 0.014), rng.uniform(0.008, 0.012)
    lid = [(rl, ztop + 0.004), (0.7 * rl, ztop + 0.012), (kr * 0.6, ztop + 0.016)]
    lid += [(kr, ztop + 0.016 + kh * 0.6), (kr * 0.7, ztop + 0.016 + kh), (0.0, ztop + 0.016 + kh)]
    body_mesh = P.revolve_section(Polygon([(0.0, 0.0), *map(tuple, body), *lid]))
    L, a = rng.uniform(0.06, 0.09), np.deg2rad(rng.uniform(35.0, 55.0))
    r0, r1 = rng.uniform(0.011, 0.015), rng.uniform(0.005, 0.007)
    spout = P.revolve_section(Polygon([(0.0, 0.0), (r0, 0.0), (r1, L), (0.0, L)]), sections=24)
    Rot = trimesh.transformations.rotation_matrix(np.pi / 2 - a, [0.0, 1.0, 0.0])
    spout.apply_transform(Rot)
    zs = Hb * rng.uniform(0.3, 0.4)
    spout.apply_translation([0.75 * R, 0.0, zs])
    z1, z2 = Hb * rng.uniform(0.25, 0.35), Hb * rng.uniform(0.75, 0.85)
    handle = _loop_handle(
        0.8 * R, z1, z2, rng.uniform(0.035, 0.045), rng.uniform(0.006, 0.008), side=-1.0
    )
    return P.union([body_mesh, spout, handle])


def make_funnel(rng: np.random.Generator) -> trimesh.Trimesh:
    """Funnel, resting mouth down: short vertical lip, conical wall, narrow spout pointing up.

    Mouth radius 0.04-0.075 m, cone 0.04-0.07 m high, spout radius 7-11 mm and 0.03-0.06 m
    long, wall 2-3 mm. Mouth down is its stable rest on a table (spout up is then graspable).
    """
    Rm, hc = rng.uniform(0.04, 0.075), rng.uniform(0.04, 0.07)
    rs, ls = rng.uniform(0.007, 0.011), rng.uniform(0.03, 0.06)
    t, hl = rng.uniform(0.002, 0.003), rng.uniform(0.005, 0.015)
    cl = np.array([(Rm, 0.0), (Rm, hl), (rs, hl + hc), (rs, hl + hc + ls)])
    return P.revolve_section(P.shell_section(cl, t, cap="flat"))


def make_ball(rng: np.random.Generator) -> trimesh.Trimesh:
    """Tennis-like ball: radius 0.031-0.037 m, up to 3 % out of round (50-70 g in the paper)."""
    r = rng.uniform(0.031, 0.037)
    s = rng.uniform(0.97, 1.03, size=3)
    return P.ellipsoid(r * s[0], r * s[1], r * s[2], subdivisions=4)
