"""Triangle meshes of a hand from its MuJoCo geoms, per link and posed by batched FK."""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Literal

import mujoco
import numpy as np
import trimesh

from ddg.errors import HandError, known
from ddg.hands._fk import check_waypoints_shape, fk

if TYPE_CHECKING:
    from ddg.hands._hand import Hand

__all__ = ["geom_mesh", "hand_meshes", "link_meshes"]

GeomSet = Literal["visual", "collision"]
_KINDS = ("visual", "collision")


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Geom g as a mesh in its body's frame, coloured by its rgba; None for planes/hfields."""
    t = model.geom_type[g]
    size = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == G.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 12])
    elif t == G.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    elif t == G.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == G.mjGEOM_ELLIPSOID:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(size)
    elif t == G.mjGEOM_MESH:
        m = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        mesh = trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv].astype(float),
            model.mesh_face[f0 : f0 + nf],
            process=False,
        )
    else:
        return None
    T = np.eye(4)
    mujoco.mju_quat2Mat(T[:3, :3].reshape(9), model.geom_quat[g])
    T[:3, 3] = model.geom_pos[g]
    mesh.apply_transform(T)
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    mesh.visual.face_colors = np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8)
    return mesh


def _selected(model: mujoco.MjModel, g: int, which: GeomSet) -> bool:
    if which == "collision":
        return bool(model.geom_contype[g] or model.geom_conaffinity[g])
    return model.geom_group[g] <= 2  # MuJoCo's viewer shows groups 0-2 by default


def _check_kind(which: str) -> None:
    if which not in _KINDS:
        raise HandError(f"unknown geom set {which!r}; known: {known(_KINDS)}")


@cache
def _body_meshes(hand: Hand, which: GeomSet) -> tuple[trimesh.Trimesh | None, ...]:
    m = hand.model
    out = []
    for b in range(1, m.nbody):
        parts = [
            geom_mesh(m, g) for g in np.flatnonzero(m.geom_bodyid == b) if _selected(m, g, which)
        ]
        parts = [p for p in parts if p is not None]
        out.append(trimesh.util.concatenate(parts) if parts else None)
    return tuple(out)


def link_meshes(hand: Hand, which: GeomSet = "visual") -> dict[str, trimesh.Trimesh]:
    """Link name -> mesh in that link's frame (pose it with ``fk``), for ``hand.links``.

    ``which``: "visual" (geom groups 0-2) or "collision" (geoms that collide). Links without
    such geoms get an empty mesh.
    """
    _check_kind(which)
    meshes = _body_meshes(hand, which)
    index = {n: i for i, n in enumerate(hand.body_names)}
    return {
        n: (meshes[index[n]] or trimesh.Trimesh()).copy() for n in hand.links
    }  # copies: callers may recolour or transform them


@cache
def _stacked(hand: Hand, which: GeomSet):
    meshes = _body_meshes(hand, which)
    verts, faces, colors, owner = [], [], [], []
    offset = 0
    for b, mesh in enumerate(meshes):
        if mesh is None:
            continue
        verts.append(mesh.vertices)
        faces.append(mesh.faces + offset)
        colors.append(mesh.visual.face_colors)
        owner.append(np.full(len(mesh.vertices), b))
        offset += len(mesh.vertices)
    return (np.concatenate(verts), np.concatenate(faces), np.concatenate(colors),
            np.concatenate(owner))  # fmt: skip


def hand_meshes(
    hand: Hand, waypoints: np.ndarray, which: GeomSet = "visual"
) -> list[trimesh.Trimesh]:
    """One merged world-frame mesh per waypoint, for waypoints (N, 7+D) or (7+D,) (m, wxyz, rad).

    Vertices of all configurations are posed at once from ``fk(..., all_bodies=True)``.
    """
    _check_kind(which)
    w = np.asarray(waypoints, dtype=float)
    check_waypoints_shape(hand, w.shape)
    w = w.reshape(-1, w.shape[-1])
    verts, faces, colors, owner = _stacked(hand, which)
    T = fk(hand, w, all_bodies=True)[:, owner]  # (N, V, 4, 4)
    posed = np.einsum("nvij,vj->nvi", T[..., :3, :3], verts) + T[..., :3, 3]
    return [trimesh.Trimesh(v, faces, face_colors=colors, process=False) for v in posed]
