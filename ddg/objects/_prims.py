"""Watertight building blocks for the procedural classes: revolved sections, sweeps, extrusions.

Every helper returns a watertight :class:`trimesh.Trimesh` with outward winding, in metres.
Revolved solids are built from a 2-D *section* (a shapely polygon in the (r, z) half-plane,
r >= 0); thin walls come from buffering a *centre line* by half the wall thickness, which gives
even walls and rounded rims without any 3-D boolean.
"""

from __future__ import annotations

import numpy as np
import shapely
import trimesh
from shapely.geometry import LineString, Polygon, box

from ddg.errors import MeshError

SECTIONS = 64
"""Angular resolution of revolved solids (segments per turn)."""

_AXIS_EPS = 1e-9
_HALF_PLANE = box(0.0, -10.0, 10.0, 10.0)


def _oriented(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Flip the winding when the signed volume is negative (outward normals)."""
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def mirrored(centerline: np.ndarray) -> np.ndarray:
    """Mirror an (N, 2) (r, z) line that starts on the axis into a full symmetric cross-section."""
    c = np.asarray(centerline, dtype=float)
    left = c[::-1].copy()
    left[:, 0] *= -1.0
    return np.vstack([left[:-1], c])


def half(section) -> Polygon:
    """Clip a (possibly mirrored) section to the r >= 0 half-plane, keeping the largest piece."""
    g = shapely.make_valid(section).intersection(_HALF_PLANE)
    if g.geom_type != "Polygon":
        polys = [p for p in getattr(g, "geoms", []) if p.geom_type == "Polygon"]
        if not polys:
            raise MeshError(f"section collapsed to {g.geom_type}; expected a polygon")
        g = max(polys, key=lambda p: p.area)
    return g


def revolve_section(section: Polygon, sections: int = SECTIONS, tol: float = 2e-4):
    """Revolve an (r, z) polygon about the z axis into a watertight solid.

    ``section`` must lie in r >= 0. If it touches the axis it must do so along one segment
    (a solid of revolution); if it does not, the result has a through hole (a ring/tube).
    ``tol`` (m) simplifies the outline to keep the face count low.
    """
    poly = half(section).simplify(tol, preserve_topology=True)
    ring = np.asarray(poly.exterior.coords)[:-1].copy()
    ring[:, 0] = np.where(ring[:, 0] < _AXIS_EPS, 0.0, ring[:, 0])
    on_axis = np.flatnonzero(ring[:, 0] == 0.0)
    if len(on_axis) == 0:
        path = np.vstack([ring, ring[:1]])
    else:
        if len(on_axis) != 2:
            raise MeshError(f"section touches the axis at {len(on_axis)} points; expected 2")
        a, b = on_axis
        # start at one axis vertex and walk the ring away from the axis segment to the other
        if b - a == 1:
            path = np.vstack([ring[b:], ring[: a + 1]])
        else:
            path = ring[a : b + 1]
    mesh = trimesh.creation.revolve(path, sections=sections)
    return _oriented(mesh)


def shell_section(centerline: np.ndarray, thickness: float, cap: str = "round") -> Polygon:
    """Thin-walled (r, z) section: the centre line buffered by half the wall ``thickness`` (m)."""
    line = LineString(np.asarray(centerline, dtype=float))
    return half(line.buffer(thickness / 2.0, cap_style=cap, join_style="round", quad_segs=4))


def filled_section(centerline: np.ndarray, thickness: float) -> Polygon:
    """The solid a vessel wall encloses: the closed centre line grown by half the wall (m)."""
    c = np.asarray(centerline, dtype=float)
    ring = mirrored(c)
    return half(Polygon(ring).buffer(thickness / 2.0, join_style="round", quad_segs=4))


def cavity_section(centerline: np.ndarray, thickness: float, extra: float = 0.05) -> Polygon:
    """The open cavity of a vessel: the centre line extended ``extra`` (m) above its rim, shrunk."""
    c = np.asarray(centerline, dtype=float)
    r_top, z_top = c[-1]
    ext = np.vstack([c, [[r_top, z_top + extra]]])
    return half(Polygon(mirrored(ext)).buffer(-thickness / 2.0, join_style="round", quad_segs=4))


def union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Manifold union of watertight meshes."""
    if len(meshes) == 1:
        return meshes[0]
    return _oriented(trimesh.boolean.union(meshes, engine="manifold"))


def difference(a: trimesh.Trimesh, b: trimesh.Trimesh | list[trimesh.Trimesh]):
    """Manifold difference ``a - b``."""
    others = b if isinstance(b, list) else [b]
    return _oriented(trimesh.boolean.difference([a, *others], engine="manifold"))


def intersection(a: trimesh.Trimesh, b: trimesh.Trimesh) -> trimesh.Trimesh:
    """Manifold intersection of two watertight meshes."""
    return _oriented(trimesh.boolean.intersection([a, b], engine="manifold"))


def tube(path: np.ndarray, radius: float | tuple[float, float], segments: int = 20):
    """Sweep a circle (or an axis-aligned ellipse ``(a, b)``, m) along an (N, 3) path, capped."""
    ra, rb = (radius, radius) if np.isscalar(radius) else radius
    t = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    profile = Polygon(np.c_[ra * np.cos(t), rb * np.sin(t)])
    return _oriented(trimesh.creation.sweep_polygon(profile, np.asarray(path, dtype=float)))


def extrude_xz(outline: Polygon, thickness: float) -> trimesh.Trimesh:
    """Extrude a polygon drawn in the (x, z) plane by ``thickness`` (m), centred on y = 0."""
    m = trimesh.creation.extrude_polygon(outline, thickness)
    # rotate +90 deg about x: polygon (u, v) at height w -> (u, -w, v)
    R = trimesh.transformations.rotation_matrix(np.pi / 2.0, [1.0, 0.0, 0.0])
    m.apply_transform(R)
    m.apply_translation([0.0, thickness / 2.0, 0.0])
    return _oriented(m)


def ellipsoid(ax: float, ay: float, az: float, subdivisions: int = 3) -> trimesh.Trimesh:
    """Axis-aligned ellipsoid with semi-axes ``(ax, ay, az)`` (m), centred at the origin."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    m.apply_scale([ax, ay, az])
    return m


def arc_path(center_xz, radii, angles, n: int = 24, y: float = 0.0) -> np.ndarray:
    """(n, 3) points of an elliptical arc at y = ``y``: x = cx + a cos t, z = cz + b sin t."""
    t = np.linspace(angles[0], angles[1], n)
    return np.c_[
        center_xz[0] + radii[0] * np.cos(t), np.full(n, y), center_xz[1] + radii[1] * np.sin(t)
    ]


def rounded_rect(x0: float, z0: float, x1: float, z1: float, r: float) -> Polygon:
    """Axis-aligned rectangle in the (x, z) plane with corner radius ``r`` (m)."""
    r = min(r, 0.49 * (x1 - x0), 0.49 * (z1 - z0))
    return box(x0 + r, z0 + r, x1 - r, z1 - r).buffer(r, quad_segs=4)


def yaw_bend(mesh: trimesh.Trimesh, amount: float, z0: float, z1: float, sharpness: float = 4.0):
    """Push vertices near the top of a revolved body outwards towards +x (a jug's pouring lip).

    The radial offset is ``amount * max(cos(theta), 0) ** sharpness * s(z)`` (m) with ``s`` a
    smoothstep from ``z0`` to ``z1``; topology is unchanged, so watertightness is kept.
    """
    v = mesh.vertices.copy()
    r = np.hypot(v[:, 0], v[:, 1])
    theta = np.arctan2(v[:, 1], v[:, 0])
    s = np.clip((v[:, 2] - z0) / max(z1 - z0, 1e-9), 0.0, 1.0)
    s = s * s * (3.0 - 2.0 * s)
    d = amount * np.maximum(np.cos(theta), 0.0) ** sharpness * s
    scale = np.where(r > 1e-9, (r + d) / np.maximum(r, 1e-9), 1.0)
    v[:, 0] *= scale
    v[:, 1] *= scale
    # lift the lip slightly as well so it reads as a spout
    v[:, 2] += 0.35 * d
    return trimesh.Trimesh(v, mesh.faces.copy(), process=False)
