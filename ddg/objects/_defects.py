"""Meshes with the defects of real asset packs and scans, made from the library's own objects.

The corpus that the repair tests and ``benchmarks/bench_repair.py`` run on: each entry is one
defect that real files have (an open bottom, UV seams, flipped faces, overlapping shells, a noisy
scan with holes, parts
exported with an internal wall), built deterministically so that a failure reproduces.
"""

from __future__ import annotations

import numpy as np
import trimesh

__all__ = ["DEFECTS", "defective_mesh"]

DEFECTS: tuple[str, ...] = (
    "open_bottom_bottle",
    "open_bottom_mug",
    "seams_can",
    "inverted_can",
    "shells_mug",
    "scan_bottle",
    "stacked_can",
)
"""Names :func:`defective_mesh` builds."""


def _drop_bottom(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    z0 = mesh.vertices[:, 2].min()
    tri_z = mesh.vertices[mesh.faces][:, :, 2].max(1)
    keep = ~((mesh.face_normals[:, 2] < -0.9) & (tri_z < z0 + 1e-3))
    return trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)


def _soup(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Every face with vertices of its own, as a UV-unwrapped export writes seams."""
    v = mesh.vertices[mesh.faces].reshape(-1, 3)
    return trimesh.Trimesh(v, np.arange(len(v)).reshape(-1, 3), process=False)


def defective_mesh(name: str) -> trimesh.Trimesh:
    """The defect ``name`` of :data:`DEFECTS`, in metres, upright (same bytes every call)."""
    from ddg.objects._model import generate

    rng = np.random.default_rng(7)
    if name == "open_bottom_bottle":
        return _drop_bottom(generate("bottle", 0).mesh)
    if name == "open_bottom_mug":
        return _drop_bottom(generate("mug", 0).mesh)
    if name == "seams_can":
        return _soup(generate("can", 0).mesh)
    if name == "inverted_can":
        can = generate("can", 1).mesh
        faces = can.faces[:, ::-1].copy()
        flip = rng.random(len(faces)) < 0.2  # a fifth flipped back: the winding is inconsistent
        faces[flip] = faces[flip][:, ::-1]
        return trimesh.Trimesh(can.vertices, faces, process=False)
    if name == "shells_mug":
        body = trimesh.creation.cylinder(radius=0.04, height=0.1, sections=48)
        body.apply_translation([0.0, 0.0, 0.05])
        handle = trimesh.creation.torus(0.03, 0.007, major_sections=32, minor_sections=12)
        handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
        handle.apply_translation([0.045, 0.0, 0.05])  # half inside the body: overlapping shells
        return trimesh.util.concatenate([body, handle])
    if name == "scan_bottle":
        bottle = generate("bottle", 2).mesh.subdivide()
        v = bottle.vertices + rng.normal(0.0, 3e-4, bottle.vertices.shape)  # 0.3 mm sensor noise
        centres = bottle.triangles_center
        seeds = centres[rng.choice(len(centres), 6, replace=False)]
        gone = (np.linalg.norm(centres[:, None] - seeds[None], axis=2) < 0.006).any(1)
        return _drop_bottom(trimesh.Trimesh(v, bottle.faces[~gone], process=False))
    if name == "stacked_can":
        # two parts exported as one mesh: the face where they meet is an internal wall, so the
        # edges of that ring belong to three faces (non-manifold)
        lower = trimesh.creation.cylinder(radius=0.033, height=0.06, sections=40)
        upper = lower.copy()
        lower.apply_translation([0.0, 0.0, 0.03])
        upper.apply_translation([0.0, 0.0, 0.09])
        both = trimesh.util.concatenate([lower, upper])
        both.merge_vertices()
        return both
    raise ValueError(f"unknown defect {name!r}; known: {', '.join(DEFECTS)}")
