"""A line glyph of a posed hand: bones from each link's origin to its child's, fingertips, and
a short tick along the palm normal, so that tens of candidate hands stay readable at once
(merged meshes of 10+ translucent hands blur into one blob)."""

from __future__ import annotations

from functools import cache

import numpy as np

from ddg.hands._fk import fk
from ddg.hands._hand import Hand
from ddg.hands._meshes import link_meshes

PALM_TICK = 0.03
"""Length of the palm-normal tick, m (the side the fingers close towards)."""


@cache
def _bones(hand: Hand) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(parent link, child link) index pairs, leaf link indices and each leaf's tip offset in
    its own frame (the mesh vertex farthest from the link's origin)."""
    m = hand.model
    names = [m.body(i).name.split("/")[-1] for i in range(m.nbody)]
    link_of = {n: k for k, n in enumerate(hand.links)}
    pairs, children = [], set()
    for b in range(1, m.nbody):
        p = int(m.body_parentid[b])
        if names[b] in link_of and p > 0 and names[p] in link_of:
            pairs.append((link_of[names[p]], link_of[names[b]]))
            children.add(link_of[names[p]])
    leaves = np.array([k for k in range(len(hand.links)) if k not in children and k != 0])
    meshes = link_meshes(hand)
    tips = []
    for k in leaves:
        v = np.asarray(meshes[hand.links[k]].vertices, np.float64)
        tips.append(v[np.argmax(np.linalg.norm(v, axis=1))] if len(v) else np.zeros(3))
    return np.asarray(pairs, np.int64).reshape(-1, 2), leaves, np.asarray(tips).reshape(-1, 3)


def skeleton_segments(hand: Hand, waypoints: np.ndarray) -> np.ndarray:
    """(N, S, 2, 3) line segments of hands posed at waypoints (N, 7 + D), world (or whatever
    frame the waypoints are in): bones, leaf links to their fingertips, the palm-normal tick."""
    w = np.asarray(waypoints, np.float64).reshape(-1, hand.waypoint_dim)
    T = fk(hand, w)  # (N, L, 4, 4)
    pairs, leaves, tips = _bones(hand)
    origin = T[:, :, :3, 3]
    bones = np.stack([origin[:, pairs[:, 0]], origin[:, pairs[:, 1]]], axis=2)
    tip_world = np.einsum("nkij,kj->nki", T[:, leaves, :3, :3], tips) + origin[:, leaves]
    to_tips = np.stack([origin[:, leaves], tip_world], axis=2)
    palm = T[:, 0]
    normal = np.einsum("nij,j->ni", palm[:, :3, :3], np.asarray(hand.palm_normal, np.float64))
    centre = origin[:, pairs[:, 1]].mean(axis=1) * 0.5 + origin[:, 0] * 0.5
    tick = np.stack([centre, centre + PALM_TICK * normal], axis=1)[:, None]
    return np.concatenate([bones, to_tips, tick], axis=1)
