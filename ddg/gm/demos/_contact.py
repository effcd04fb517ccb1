"""Kinematic contact tools for scripted demonstrations: link distances, closing to contact.

A finger "at contact" is the configuration on its closing path where one of its links first
comes within a small gap of the object's surface. Distances are measured from points sampled
on each link's collision geoms (posed by :func:`ddg.hands.fk`) to the placed object mesh, with
open3d's raycasting scene (signed: negative inside the mesh).
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import ConfigError
from ddg.hands import fk, link_meshes

if TYPE_CHECKING:
    import trimesh

    from ddg.hands import Hand

__all__ = [
    "ObjectDistance",
    "close_to_contact",
    "finger_joint_indices",
    "link_distances",
    "link_points",
]

_POINTS_PER_LINK = 160


@cache
def _link_points_cached(hand: Hand) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(0)
    out = []
    for name in hand.links:
        mesh = link_meshes(hand, "collision")[name]
        if len(mesh.faces) == 0:
            out.append(np.zeros((0, 3)))
            continue
        # Area-weighted surface samples plus the vertices, so thin ends are covered.
        areas = mesh.area_faces / mesh.area_faces.sum()
        f = rng.choice(len(mesh.faces), _POINTS_PER_LINK, p=areas)
        uv = rng.random((_POINTS_PER_LINK, 2))
        flip = uv.sum(1) > 1
        uv[flip] = 1 - uv[flip]
        tri = mesh.vertices[mesh.faces[f]]
        pts = tri[:, 0] + uv[:, :1] * (tri[:, 1] - tri[:, 0]) + uv[:, 1:] * (tri[:, 2] - tri[:, 0])
        out.append(np.vstack([pts, mesh.vertices]))
    return tuple(out)


def link_points(hand: Hand) -> tuple[np.ndarray, ...]:
    """Per link of ``hand.links``: (P_l, 3) surface points of its collision geoms, link frame, m."""
    return _link_points_cached(hand)


class ObjectDistance:
    """Signed distance (m, negative inside) from world points to one world-frame mesh."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        import open3d as o3d

        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
            o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
        )

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(...,) signed distances of points (..., 3), m."""
        import open3d as o3d

        p = np.asarray(points, dtype=np.float32)
        flat = o3d.core.Tensor(p.reshape(-1, 3))
        d = self._scene.compute_signed_distance(flat).numpy()
        return d.reshape(p.shape[:-1]).astype(np.float64)


def link_distances(
    hand: Hand, waypoints: np.ndarray, dist: ObjectDistance, links: list[int] | None = None
) -> np.ndarray:
    """(..., L') smallest signed distance of each link's surface to the object, m.

    waypoints: (..., 7+D); ``links`` indexes ``hand.links`` (default: all of them).
    """
    w = np.asarray(waypoints, dtype=np.float64)
    T = fk(hand, w)
    idx = range(len(hand.links)) if links is None else links
    pts = link_points(hand)
    out = []
    for li in idx:
        p = pts[li]
        if len(p) == 0:
            out.append(np.full(w.shape[:-1], np.inf))
            continue
        Tl = T[..., li, :, :]
        world = np.einsum("...ij,pj->...pi", Tl[..., :3, :3], p) + Tl[..., None, :3, 3]
        out.append(dist(world).min(axis=-1))
    return np.stack(out, axis=-1)


def _lowest_point(hand: Hand, waypoints: np.ndarray, links: list[int]) -> np.ndarray:
    """(N,) lowest world z of the ``links``' surface points for waypoints (N, 7+D), m."""
    T = fk(hand, waypoints)
    pts = link_points(hand)
    z = [
        (np.einsum("nj,pj->np", T[:, li, 2, :3], pts[li]) + T[:, li, None, 2, 3]).min(1)
        for li in links
        if len(pts[li])
    ]
    return np.min(z, axis=0)


def finger_joint_indices(hand: Hand, finger: str) -> list[int]:
    """Indices into the joint vector of the joints named ``<finger>_*`` (ABD, IN, OUT, TIP)."""
    idx = [i for i, n in enumerate(hand.joint_names) if n.startswith(finger + "_")]
    if not idx:
        raise ConfigError(f"hand {hand.name!r} has no joints for finger {finger!r}")
    return idx


def close_to_contact(
    hand: Hand,
    pose: np.ndarray,
    q_from: np.ndarray,
    q_to: np.ndarray,
    dist: ObjectDistance,
    fingers: tuple[str, ...],
    gap: float = 0.002,
    steps: int = 120,
    table_gap: float = 0.005,
) -> tuple[np.ndarray, dict[str, float]]:
    """Close each of ``fingers`` from ``q_from`` towards ``q_to`` (D,) until it touches.

    pose: (7,) wrist position (m) + wxyz quaternion. Each finger moves alone along the straight
    joint path (its outer joints then keep closing after an inner link stops, stage by stage);
    it stops at the last step before any of its links comes within ``gap`` m of the
    object, or within ``table_gap`` m of the table top (z = 0), which the trial's precheck
    forbids (fingers that never touch reach ``q_to``). Other joints keep ``q_from``. Returns the
    configuration (D,) and, per finger, the fraction of its first stage it travelled.
    """
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    pose = np.asarray(pose, float)
    q = q_from.copy()
    t = np.linspace(0.0, 1.0, steps + 1)
    travelled = {}
    for finger in fingers:
        ji = finger_joint_indices(hand, finger)
        li = [i for i, f in enumerate(hand.link_finger) if f == finger]
        # Stage k moves joints ji[k:] and watches links li[k-1:]: once the proximal link
        # touches, the outer phalanges keep curling round the object (a wrap, not a poke).
        for k in range(1, len(ji)):
            moving = ji[:1] + ji[k:] if k == 1 else ji[k:]
            watched = li[k - 1 :] if k - 1 < len(li) else li[-1:]
            start = q[moving].copy()
            qs = np.repeat(q[None], len(t), 0)
            qs[:, moving] = start + t[:, None] * (q_to[moving] - start)
            w = np.concatenate([np.repeat(pose[None], len(t), 0), qs], 1)
            d = link_distances(hand, w, dist, watched).min(axis=1)
            z = _lowest_point(hand, w, li)
            hit = np.flatnonzero((d < gap) | (z < table_gap))
            n = len(t) - 1 if len(hit) == 0 else max(0, int(hit[0]) - 1)
            q[moving] = qs[n, moving]
            if k == 1:
                travelled[finger] = float(t[n])
    return q, travelled
