"""Repair of real-world meshes into closed solids: open bottoms, seams, flipped faces, shells.

Asset packs and scans are rarely watertight: bottles and mugs come with open bottoms, UV seams
duplicate vertices, normals are flipped, a handle is a separate shell that overlaps the body, a
scan has holes and noise. The trial, the convex decomposition and the GM need a closed,
outward-wound solid, so :func:`repair_mesh` tries three stages, each only when the one before
leaves the mesh unusable:

1. **clean-up**: weld vertices that coincide (seams that differ only in UV or normal), drop
   duplicate and degenerate faces, make the winding consistent and outward. The surface is kept
   exactly.
2. **caps**: close every boundary loop (an open bottom, a missing lid, a scan's holes) with a fan
   of triangles from the loop's centroid, then merge the closed shells into one solid by a
   manifold union (manifold3d). The original surface is kept exactly; only holes gain triangles.
3. **wrap**: a voxel shrink-wrap for what stays broken (non-manifold edges, shells that are not
   closed, holes that are not simple loops). The unsigned distance to the surface (stage 2's caps
   included) is sampled on a grid of edge ``h``; the outside is flood-filled through the grid
   points farther than ``h`` from the surface; marching cubes gives its boundary, the surface
   offset outwards by ``h``; that mesh is decimated (quadric, to about 30k faces) and each vertex
   is pulled back along its closest-point direction to :data:`WRAP_OFFSET_M` from the original
   surface. Gaps narrower than
   about ``2 h`` close; a thin sheet becomes a plate ``2 × WRAP_OFFSET_M`` thick. ``h`` is the
   largest extent / 256, clamped to 0.4–1.5 mm, so the outer surface stays within about 1 mm.

:func:`surface_deviation` measures how far the original surface lies from the repaired one; the
report carries it, and the one-line notice that ``load_user_mesh`` prints quotes it.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import trimesh

from ddg.errors import MeshError

__all__ = ["RepairReport", "WRAP_OFFSET_M", "repair_mesh", "surface_deviation"]

WRAP_OFFSET_M = 2e-4
"""Distance (m) at which the wrap stage leaves its vertices outside the original surface."""

_WRAP_CELLS = 256
_WRAP_H_RANGE_M = (4e-4, 1.5e-3)
_WRAP_FACE_TARGETS = (30_000, 24_000, 40_000, 60_000)
_BLOCK = 4  # fine grid points per coarse block edge in the two-level distance sampling


@dataclasses.dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_mesh` did to a mesh."""

    stage: str
    """'none' (already closed), 'clean-up', 'caps' or 'wrap'."""
    steps: tuple[str, ...]
    """Human-readable actions, in order."""
    max_deviation_m: float
    """Largest distance from the original surface to the repaired one (m; 0 for stages 1-2)."""
    mean_deviation_m: float
    """Mean of that distance over surface samples (m)."""
    seconds: float
    """Wall time of the repair."""

    @property
    def changed(self) -> bool:
        """True when the mesh was modified."""
        return self.stage != "none"

    def notice(self, name: str) -> str:
        """One line for the user: what was done and how far the original surface moved."""
        what = "; ".join(self.steps)
        return (
            f"mesh {name} was not a closed solid: {what}; original surface within "
            f"{self.max_deviation_m * 1e3:.2f} mm (mean {self.mean_deviation_m * 1e3:.2f} mm), "
            f"{self.seconds:.2f} s"
        )


def _is_solid(mesh: trimesh.Trimesh) -> bool:
    return bool(
        len(mesh.faces) > 0
        and mesh.is_watertight
        and mesh.is_winding_consistent
        and mesh.volume > 0
    )


def _outward(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    trimesh.repair.fix_normals(mesh, multibody=True)
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
    return mesh


def _clean(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, list[str]]:
    steps: list[str] = []
    m = trimesh.Trimesh(mesh.vertices.copy(), mesh.faces.copy(), process=False)
    nv = len(m.vertices)
    m.merge_vertices(merge_tex=True, merge_norm=True)
    if len(m.vertices) < nv:
        steps.append(f"welded {nv - len(m.vertices)} duplicated vertices")
    nf = len(m.faces)
    m.update_faces(m.nondegenerate_faces())
    m.update_faces(m.unique_faces())
    m.remove_unreferenced_vertices()
    if len(m.faces) < nf:
        steps.append(f"dropped {nf - len(m.faces)} degenerate or duplicate faces")
    if len(m.faces) == 0:
        return m, steps
    winding_ok = m.is_winding_consistent
    _outward(m)
    if not winding_ok:
        steps.append("made the winding consistent and outward")
    return m, steps


def _boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(K, 2) directed edges used by exactly one face, in that face's order."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    return directed[counts[inverse.ravel()] == 1]


def _boundary_cycles(edges: np.ndarray) -> list[np.ndarray]:
    """Split directed boundary edges into simple cycles: where holes touch at a vertex, each hole
    is closed on its own, so no cap edge is shared by more than two faces."""
    outgoing: dict[int, list[int]] = {}
    for i, a in enumerate(edges[:, 0].tolist()):
        outgoing.setdefault(a, []).append(i)
    used = np.zeros(len(edges), bool)
    cycles = []
    for first in range(len(edges)):
        if used[first]:
            continue
        path: list[int] = []
        seen: dict[int, int] = {int(edges[first, 0]): 0}  # vertex -> position in path
        e = first
        while e is not None:
            used[e] = True
            path.append(e)
            end = int(edges[e, 1])
            if end in seen:  # a closed loop: cut it off the walk
                cut = seen[end]
                cycles.append(np.asarray(path[cut:]))
                for j in path[cut:]:
                    seen.pop(int(edges[j, 0]), None)
                del path[cut:]
                seen[end] = cut
            else:
                seen[end] = len(path)
            nxt = [j for j in outgoing.get(end, ()) if not used[j]]
            e = nxt[0] if nxt else None
        if len(path) >= 2:  # an open chain (inconsistent winding): cap what was walked
            cycles.append(np.asarray(path))
    return cycles


def _cap_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """Close each boundary loop with a centroid fan; returns (mesh, holes capped)."""
    edges = _boundary_edges(mesh.faces)
    if len(edges) == 0:
        return mesh, 0
    v = mesh.vertices
    cycles = _boundary_cycles(edges)
    centres = np.stack([v[edges[c, 0]].mean(0) for c in cycles])
    caps = []
    for k, c in enumerate(cycles):
        # the cap walks each boundary edge the other way round, so the winding stays consistent
        caps.append(np.column_stack([edges[c, 1], edges[c, 0], np.full(len(c), len(v) + k)]))
    capped = trimesh.Trimesh(np.vstack([v, centres]), np.vstack([mesh.faces, *caps]), process=False)
    return capped, len(cycles)


def _union(mesh: trimesh.Trimesh, shells: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    """One solid from ``shells``, the closed shells of ``mesh`` (manifold3d union); None if one
    is not closed."""
    import manifold3d

    if len(shells) == 1:
        return mesh if _is_solid(mesh) else None
    solids = []
    for s in shells:
        s = _outward(s)
        if not _is_solid(s):
            return None
        man = manifold3d.Manifold(
            manifold3d.Mesh(
                vert_properties=np.asarray(s.vertices, np.float32),
                tri_verts=np.asarray(s.faces, np.uint32),
            )
        )
        if man.status() != manifold3d.Error.NoError:
            return None
        solids.append(man)
    out = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add).to_mesh()
    merged = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts))
    return merged if _is_solid(merged) else None


def _raycasting(mesh: trimesh.Trimesh):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)),
    )
    return scene


def _distances(scene, points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


def _wrap_grid_distance(scene, lo: np.ndarray, h: float, dims: np.ndarray) -> np.ndarray:
    """Unsigned distance at every grid point, exact wherever it is below ``2 h``.

    Blocks of ``_BLOCK``³ points whose centre lies farther than ``2 h`` + the block's half
    diagonal get that centre's lower bound instead of exact values: no grid edge there crosses
    the ``h`` level that marching cubes extracts.
    """
    nb = dims // _BLOCK
    half_diag = 0.5 * np.sqrt(3.0) * (_BLOCK - 1) * h
    centre_ijk = (np.indices(nb).reshape(3, -1).T * _BLOCK + 0.5 * (_BLOCK - 1)).astype(np.float64)
    d_centre = _distances(scene, lo + centre_ijk * h)
    near = d_centre < 2.0 * h + half_diag + 1e-9
    field = np.repeat(
        np.repeat(np.repeat((d_centre - half_diag).reshape(nb), _BLOCK, 0), _BLOCK, 1), _BLOCK, 2
    ).astype(np.float32)
    offs = np.indices((_BLOCK,) * 3).reshape(3, -1).T
    blocks = np.indices(nb).reshape(3, -1).T[near] * _BLOCK
    ijk = (blocks[:, None, :] + offs[None, :, :]).reshape(-1, 3)
    field[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = _distances(scene, lo + ijk * h)
    return field


def _wrap(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, float]:
    """The voxel shrink-wrap of stage 3; returns (solid, grid edge h in m)."""
    import fast_simplification
    import open3d as o3d
    from scipy import ndimage
    from skimage.measure import marching_cubes

    extent = float(mesh.extents.max())
    h = float(np.clip(extent / _WRAP_CELLS, *_WRAP_H_RANGE_M))
    pad = 3 * h
    lo = mesh.bounds[0] - pad
    dims = np.ceil((mesh.bounds[1] + pad - lo) / h).astype(int) + 1
    dims = ((dims + _BLOCK - 1) // _BLOCK) * _BLOCK
    scene = _raycasting(mesh)
    dist = _wrap_grid_distance(scene, lo, h, dims)
    labels, _ = ndimage.label(dist > h)
    outside = labels == labels[0, 0, 0]
    field = np.where(outside, dist, 0.0).astype(np.float32)
    verts, faces, _, _ = marching_cubes(field, level=h, spacing=(h, h, h))
    shell = trimesh.Trimesh(verts + lo, faces)
    for target in _WRAP_FACE_TARGETS:  # the decimation is not always watertight: try a few sizes
        if len(shell.faces) <= target:
            break
        v, f = fast_simplification.simplify(
            np.asarray(shell.vertices, np.float32), np.asarray(shell.faces, np.int64),
            target_count=target,
        )  # fmt: skip
        small = _outward(trimesh.Trimesh(v, f))
        if _is_solid(small):
            shell = small
            break
    closest = scene.compute_closest_points(o3d.core.Tensor(np.asarray(shell.vertices, np.float32)))[
        "points"
    ].numpy()
    away = shell.vertices - closest
    norm = np.linalg.norm(away, axis=1, keepdims=True)
    pull = (norm > WRAP_OFFSET_M)[:, 0]
    v = shell.vertices.copy()
    v[pull] = closest[pull] + away[pull] / norm[pull] * WRAP_OFFSET_M
    wrapped = _outward(trimesh.Trimesh(v, shell.faces))
    if not _is_solid(wrapped):  # the pull-back folded a crease: keep the offset surface
        wrapped = _outward(shell)
    return wrapped, h


def surface_deviation(
    original: trimesh.Trimesh,
    repaired: trimesh.Trimesh,
    interior_depth: float = 5e-5,
    n: int = 20_000,
    seed: int = 0,
) -> tuple[float, float]:
    """(max, mean) distance (m) from ``n`` samples of ``original``'s outer surface to ``repaired``.

    Samples deeper than ``interior_depth`` (m) inside ``repaired`` (a closed solid) are interior
    surface, e.g. the part of a handle shell inside the body that the union swallowed, or an
    internal wall, and are not counted.
    """
    import open3d as o3d

    points, _ = trimesh.sample.sample_surface(original, n, seed=seed)
    signed = (
        _raycasting(repaired)
        .compute_signed_distance(o3d.core.Tensor(np.asarray(points, np.float32)))
        .numpy()
    )
    outer = signed > -interior_depth
    d = np.abs(signed[outer]) if outer.any() else np.zeros(1)
    return float(d.max()), float(d.mean())


def repair_mesh(mesh: trimesh.Trimesh, name: str = "mesh") -> tuple[trimesh.Trimesh, RepairReport]:
    """A closed, outward-wound copy of ``mesh`` (m) and what was done (see the module docstring).

    Raises MeshError, naming ``name``, for a mesh with no triangles or no volume (a flat sheet).
    """
    t0 = time.perf_counter()
    if len(mesh.faces) == 0:
        raise MeshError(f"{name} holds no triangles")
    if _is_solid(mesh) and mesh.body_count == 1:
        return mesh.copy(), RepairReport("none", (), 0.0, 0.0, time.perf_counter() - t0)
    cleaned, steps = _clean(mesh)
    if len(cleaned.faces) == 0:
        raise MeshError(f"{name} holds only degenerate triangles")
    single = _is_solid(cleaned) and cleaned.body_count == 1
    stage, result = "clean-up", cleaned if single else None
    depth = 5e-5  # stages 1-2 keep the outer surface exactly: anything deeper is interior
    if result is None:
        capped, holes = _cap_holes(cleaned)
        capped = _outward(capped)
        if holes:
            steps.append(f"capped {holes} hole{'s' * (holes != 1)}")
        shells = capped.split(only_watertight=False)
        n_shells = len(shells)
        result = _union(capped, shells)
        stage = "caps"
        if result is not None and n_shells > 1:
            steps.append(f"united {n_shells} shells")
        if result is None:
            result, h = _wrap(capped)
            stage, depth = "wrap", h + WRAP_OFFSET_M
            steps.append(f"rebuilt by a {h * 1e3:.2f} mm voxel wrap")
    if not _is_solid(result):
        raise MeshError(f"{name} could not be made a closed solid ({'; '.join(steps)})")
    thinnest = float(np.sort(result.extents)[0])
    if thinnest < 1e-3:
        raise MeshError(f"{name} is flat ({thinnest * 1e3:.2f} mm thick); expected a solid object")
    dmax, dmean = surface_deviation(cleaned, result, interior_depth=depth)
    return result, RepairReport(stage, tuple(steps), dmax, dmean, time.perf_counter() - t0)
