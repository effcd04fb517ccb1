"""Grasp generation (paper eq. 8): sample, then improve every candidate together.

Initial grasps: a query density k chosen at random by its contact model's mass, a link pose
s ~ Q_k, a configuration h_c ~ C; the wrist follows from the kinematics,
``T_world_wrist = s · T_wrist_link_k(h_c)⁻¹`` (fk at h_c with an identity wrist).

Improvement: stochastic hill-climbing on
``E = log C(h_c) + Σ_i log Q_i(T_world_link_i(h_w, h_c)) + penetration``, all candidates in one
batch. Each step a candidate proposes either a wrist move (Gaussian translation and a random
rotation about the centroid of its contact links, which keeps the contacts' lever arms short) or
a joint move (Gaussian, clipped to the limits, coupled), with probability ½ each; it is kept
when E rises. Step sizes shrink geometrically to ``step_decay`` of their start. After each
``prune_at`` fraction of the steps only the best ``prune_keep`` fraction survives.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ddg.geometry import as_generator, invert, matrix_to_quat
from ddg.gm._collision import PenetrationGrid
from ddg.gm._config_model import ConfigModel
from ddg.gm._params import GM1Params
from ddg.gm._query import QueryDensity
from ddg.hands import Hand, fk

__all__ = ["Candidates", "generate_grasps"]


@dataclasses.dataclass(frozen=True, eq=False)
class Candidates:
    """Grasps sorted best first: ``grasps`` (M, 7+D) wrist pose + joints, ``energy`` (M,) log."""

    grasps: np.ndarray
    energy: np.ndarray


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors (rad) → (N, 3, 3) matrices."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = w / np.maximum(th[:, :, 0], 1e-12)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(0, 2, 1)
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)


class _Energy:
    """E(h_w, h_c) for batches; remembers the link poses of the last evaluation."""

    def __init__(self, hand, config, queries, link_idx, grid, points, owner):
        self.hand, self.config, self.queries, self.link_idx = hand, config, queries, link_idx
        self.grid, self.points, self.owner = grid, points, owner

    def __call__(self, pos, R, q):
        w = np.concatenate([pos, matrix_to_quat(R), q], axis=1)
        T = fk(self.hand, w)
        e = self.config.logpdf(q)
        Tc = T[:, self.link_idx]
        qc = matrix_to_quat(Tc[..., :3, :3])
        for c, qd in enumerate(self.queries):  # links, not candidates
            e = e + qd.evaluate_pq(Tc[:, c, :3, 3], qc[:, c])
        if self.grid is not None:
            To = T[:, self.owner]
            x = np.einsum("npij,pj->npi", To[..., :3, :3], self.points) + To[..., :3, 3]
            e = e + self.grid.penalty(x)
        return e, T


def generate_grasps(
    hand: Hand,
    config: ConfigModel,
    queries: list[QueryDensity],
    masses: np.ndarray,
    rng,
    params: GM1Params | None = None,
    n_keep: int = 10,
    grid: PenetrationGrid | None = None,
    hand_pts: tuple[np.ndarray, np.ndarray] | None = None,
) -> Candidates:
    """Generate and improve grasps for one grasp model's query densities.

    Args:
        hand: the hand the model was learned for.
        config: its configuration model C.
        queries: its query densities Q_i (one per contact model), world frame.
        masses: (len(queries),) contact model masses (choice weights of the first link).
        rng: Generator or seed; the same seed gives the same grasps bit for bit.
        params: candidate count, steps, step sizes and pruning.
        n_keep: grasps returned (never pruned below this).
        grid: penetration grid of the new cloud (None: no penetration expert).
        hand_pts: collision points and their link indices (from ``hand_points``) for ``grid``.
    """
    params = params or GM1Params()
    g = as_generator(rng)
    n = max(params.n_candidates, n_keep)
    link_idx = [hand.links.index(qd.link) for qd in queries]
    p = np.asarray(masses, dtype=np.float64)
    k = g.choice(len(queries), size=n, p=p / p.sum())
    s = np.empty((n, 4, 4))
    for i, qd in enumerate(queries):  # links, not candidates
        sel = np.flatnonzero(k == i)
        s[sel] = qd.sample(g, len(sel))
    q = config.sample(g, n)
    if params.couple_joints:
        q = hand.apply_coupling(q)
    w0 = np.concatenate([np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)), q], axis=1)
    T_wrist_link = fk(hand, w0)[np.arange(n), np.asarray(link_idx)[k]]
    T_world_wrist = s @ invert(T_wrist_link)
    pos, R = T_world_wrist[:, :3, 3].copy(), T_world_wrist[:, :3, :3].copy()
    pts, owner = hand_pts if hand_pts is not None else (None, None)
    energy = _Energy(hand, config, queries, link_idx, grid if pts is not None else None, pts, owner)
    e, T = energy(pos, R, q)
    prune = {
        int(round(a * params.n_steps)): f
        for a, f in zip(params.prune_at, params.prune_keep, strict=True)
    }
    d = hand.n_joints
    for step in range(params.n_steps):  # steps; every candidate moves in one batch
        if step in prune:
            m = max(n_keep, int(np.ceil(prune[step] * len(e))))
            best = np.argsort(-e, kind="stable")[:m]
            pos, R, q, e, T = pos[best], R[best], q[best], e[best], T[best]
        m = len(e)
        scale = params.step_decay ** (step / max(params.n_steps - 1, 1))
        wrist = g.random(m) < 0.5
        dp = params.step_position * scale * g.standard_normal((m, 3))
        Rd = _rodrigues(params.step_rotation * scale * g.standard_normal((m, 3)))
        dq = params.step_joints * scale * g.standard_normal((m, d))
        pivot = T[:, link_idx][..., :3, 3].mean(axis=1)
        pos_new = np.where(
            wrist[:, None], pivot + np.einsum("nij,nj->ni", Rd, pos - pivot) + dp, pos
        )
        R_new = np.where(wrist[:, None, None], Rd @ R, R)
        q_new = np.where(wrist[:, None], q, np.clip(q + dq, hand.lower, hand.upper))
        if params.couple_joints:
            q_new = hand.apply_coupling(q_new)
        e_new, T_new = energy(pos_new, R_new, q_new)
        up = e_new > e
        pos, R, q = (
            np.where(up[:, None], pos_new, pos),
            np.where(up[:, None, None], R_new, R),
            np.where(up[:, None], q_new, q),
        )
        e, T = np.where(up, e_new, e), np.where(up[:, None, None, None], T_new, T)
    best = np.argsort(-e, kind="stable")[:n_keep]
    grasps = np.concatenate([pos[best], matrix_to_quat(R[best]), q[best]], axis=1)
    return Candidates(grasps, e[best])
