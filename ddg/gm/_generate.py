"""Grasp generation (paper eq. 8): sample, then improve every candidate together.

Initial grasps: a query density k chosen at random by its contact model's mass, a link pose
s ~ Q_k, a configuration h_c ~ C; the wrist follows from the kinematics,
``T_world_wrist = s · T_wrist_link_k(h_c)⁻¹`` (fk at h_c with an identity wrist).

Improvement: stochastic hill-climbing on
``E = log C(h_c) + Σ_i log Q_i(T_world_link_i(h_w, h_c)) + penetration``, all candidates (of
every grasp model, in :func:`generate_grasps_batch`) in one batch. Each step a candidate proposes
either a wrist move (Gaussian translation and a random rotation about the centroid of its contact
links, which keeps the contacts' lever arms short) or a joint move (Gaussian, clipped to the
limits, coupled), with probability ½ each; it is kept when E rises. Step sizes shrink
geometrically to ``step_decay`` of their start. After each ``prune_at`` fraction of the steps
only the best ``prune_keep`` fraction survives. The search finds the query densities' tail
kernels approximately (``query_tail_eps``, see ``_query.py``); the survivors are re-scored
exactly at the end, and that E ranks them and is returned. With ``approach_table`` the
penetration term also penalises the table under the hand at the approach's first waypoint (the
model's pregrasp h^t, backed off ``approach_distance`` along the palm normal, as
``GM1.trajectories`` makes it). The whole path is checked after the search, on the survivors
(``approach_path_checks`` poses along it, the joints moving from h^t to the grasp's): their
energy's first-waypoint table term is replaced by the path's worst pose, and of a model's
survivors those whose hand points stay above ``table_z`` the whole way are kept first. The
search's own steps are unchanged by the check (it would cost a forward kinematics per pose).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.special import logsumexp

from ddg.errors import ConfigError
from ddg.geometry import as_generator, invert, matrix_to_quat
from ddg.gm._collision import PenetrationGrid
from ddg.gm._config_model import ConfigModel
from ddg.gm._params import GM1Params
from ddg.gm._query import DensityIndex, QueryDensity
from ddg.hands import Hand, fk

__all__ = ["Candidates", "generate_grasps", "generate_grasps_batch"]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclasses.dataclass(frozen=True, eq=False)
class Candidates:
    """Grasps sorted best first: ``grasps`` (M, 7+D) wrist pose + joints, ``energy`` (M,) log,
    ``clear`` (M,) bool: the hand points stay above the table along the whole approach."""

    grasps: np.ndarray
    energy: np.ndarray
    clear: np.ndarray | None = None


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors (rad) → (N, 3, 3) matrices."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = w / np.maximum(th[:, :, 0], 1e-12)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(0, 2, 1)
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)


class _Energy:
    """E(h_w, h_c) for a batch of candidates of several grasp models; also returns the link poses.

    Candidate c belongs to grasp model ``mid[c]``; its pairs (candidate, contact link) are
    evaluated in one :class:`DensityIndex` over every model's query densities.
    """

    def __init__(self, hand, configs, queries, link_idx, grid, points, owner, approach=0.0):
        self.hand, self.link_idx, self.grid = hand, link_idx, grid
        # A density shared by several models (GM2's cluster prototypes) is in the index once.
        unique: dict[int, int] = {}
        dens: list[QueryDensity] = []
        self.density_id = np.full((len(queries), max(len(qds) for qds in queries)), -1)
        for m, qds in enumerate(queries):
            for k, qd in enumerate(qds):
                if id(qd) not in unique:
                    unique[id(qd)] = len(dens)
                    dens.append(qd)
                self.density_id[m, k] = unique[id(qd)]
        self.index = DensityIndex(dens)
        # The configuration models, stacked: (M, G, D) centres, (M, G) log weights, (M,) σ.
        g = max(c.n_gamma for c in configs)
        self.centres = np.zeros((len(configs), g, hand.n_joints))
        self.log_w = np.full((len(configs), g), -np.inf)
        for m, c in enumerate(configs):
            self.centres[m, : c.n_gamma], self.log_w[m, : c.n_gamma] = c.centres, c.log_weights
        self.sigma = np.array([c.sigma for c in configs])
        if grid is not None:  # link-frame points as (L, 4, P_max) blocks: one matmul per batch
            self.links, counts = np.unique(owner, return_counts=True)
            self.blocks = np.zeros((len(self.links), 4, counts.max()))
            self.valid = np.arange(counts.max()) < counts[:, None]
            for a, li in enumerate(self.links):
                self.blocks[a, :3, : counts[a]] = points[owner == li].T
                self.blocks[a, 3, : counts[a]] = 1.0
        self.approach = None
        self.approach_distance = approach
        self.pregrasp = np.array([c.pregrasp for c in configs])
        if grid is not None and approach > 0:  # the hand at the approach's first waypoint
            w0 = np.zeros((len(configs), 7 + hand.n_joints))
            w0[:, 3] = 1.0
            w0[:, 7:] = [c.pregrasp for c in configs]
            x0 = (fk(hand, w0)[:, self.links, :3, :] @ self.blocks).transpose(0, 1, 3, 2)
            # (M, P, 3): wrist-frame points at h^t, backed off along the palm normal.
            self.approach = x0[:, self.valid] - approach * np.asarray(hand.palm_normal)

    def pairs(self, mid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(candidate, link, density id) of every contact link of candidates of models ``mid``."""
        n_links = np.array([len(li) for li in self.link_idx])[mid]
        cand = np.repeat(np.arange(len(mid)), n_links)
        k = np.arange(len(cand)) - np.repeat(np.cumsum(n_links) - n_links, n_links)
        link = np.concatenate([np.asarray(self.link_idx[m]) for m in mid])
        den = self.density_id[mid[cand], k]
        o = np.argsort(den, kind="stable")  # by density: the tree's memory is walked in order
        return cand[o], link[o], den[o]

    def __call__(self, mid, pairs, pos, R, q, tail_eps: float = 0.0):
        w = np.concatenate([pos, matrix_to_quat(R), q], axis=1)
        T = fk(self.hand, w)
        s = self.sigma[mid]
        d2 = np.sum((q[:, None] - self.centres[mid]) ** 2, axis=-1)
        logk = -0.5 * d2 / s[:, None] ** 2 - q.shape[1] * (np.log(s) + 0.5 * _LOG_2PI)[:, None]
        e = logsumexp(logk + self.log_w[mid], axis=1)
        cand, link, den = pairs
        Tc = T[cand, link]
        lq = self.index.evaluate_pq(den, Tc[:, :3, 3], matrix_to_quat(Tc[:, :3, :3]), tail_eps)
        e = e + np.bincount(cand, weights=lq, minlength=len(mid))
        if self.grid is not None:
            x = self.points(T)
            e = e + self.grid.penalty(x)
        if self.approach is not None:  # the table only: the object is approach_distance away
            z0 = np.matmul(self.approach[mid], R[:, 2, :, None])[..., 0] + pos[:, 2:3]
            d0 = np.maximum(self.grid.table_z - z0, 0.0)
            e = e - np.sum(d0**2, axis=1) / self.grid.sigma**2
        return e, T

    def points(self, T: np.ndarray) -> np.ndarray:
        """(N, P, 3) world hand points of link poses T (N, L, 4, 4)."""
        return (T[:, self.links, :3, :] @ self.blocks).transpose(0, 1, 3, 2)[:, self.valid]

    def path_table(self, mid, pos, R, q, n_checks: int) -> np.ndarray:
        """(K, N) the table term −Σ_p (d_p/σ)² at ``n_checks`` poses along each candidate's
        straight approach, from its first waypoint (u = 0: wrist backed off along the palm
        normal, its model's h^t) to the grasp (u = 1), joints moving linearly between."""
        n = len(mid)
        u = np.linspace(0.0, 1.0, n_checks)[:, None, None]  # (K, 1, 1)
        normal = R @ np.asarray(self.hand.palm_normal, dtype=np.float64)  # (N, 3)
        p = pos[None] - (1.0 - u) * self.approach_distance * normal[None]  # (K, N, 3)
        qk = self.pregrasp[mid][None] + u * (q - self.pregrasp[mid])[None]  # (K, N, D)
        quat = np.broadcast_to(matrix_to_quat(R)[None], (n_checks, n, 4))
        w = np.concatenate([p, quat, qk], axis=2).reshape(n_checks * n, -1)
        T = fk(self.hand, w)
        z = self.points(T)[..., 2]
        d = np.maximum(self.grid.table_z - z, 0.0)
        return -(np.sum(d**2, axis=1) / self.grid.sigma**2).reshape(n_checks, n)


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
    return generate_grasps_batch(
        hand, [(config, queries, masses)], [rng], params, n_keep, grid, hand_pts
    )[0]


def generate_grasps_batch(
    hand: Hand,
    models: list[tuple[ConfigModel, list[QueryDensity], np.ndarray]],
    rngs: list,
    params: GM1Params | None = None,
    n_keep: int | list[int] = 10,
    grid: PenetrationGrid | None = None,
    hand_pts: tuple[np.ndarray, np.ndarray] | None = None,
    n_candidates: list[int] | None = None,
) -> list[Candidates]:
    """:func:`generate_grasps` for several grasp models at once, one batch for all candidates.

    ``models`` holds (config, queries, masses) per grasp model and ``rngs`` a Generator or seed
    for each; model m's grasps depend on ``rngs[m]`` only (its own draws, in the same order as
    a search of that model alone), so the same seeds give the same grasps. ``n_keep`` and
    ``n_candidates`` (default ``params.n_candidates``) may be given per model.
    """
    params = params or GM1Params()
    if len(rngs) != len(models):
        raise ConfigError(f"one rng per grasp model: got {len(rngs)} for {len(models)} models")
    gens = [as_generator(r) for r in rngs]
    keeps = [n_keep] * len(models) if isinstance(n_keep, int | np.integer) else list(n_keep)
    starts = n_candidates or [params.n_candidates] * len(models)
    if len(keeps) != len(models) or len(starts) != len(models):
        raise ConfigError(f"n_keep and n_candidates need one value per grasp model ({len(models)})")
    link_idx = [[hand.links.index(qd.link) for qd in qds] for _, qds, _ in models]
    pos, R, q = [], [], []
    for (config, qds, masses), g, li, n0, nk in zip(models, gens, link_idx, starts, keeps,
                                                    strict=True):  # fmt: skip
        n = max(n0, nk)
        p = np.asarray(masses, dtype=np.float64)
        k = g.choice(len(qds), size=n, p=p / p.sum())
        s = np.empty((n, 4, 4))
        for i, qd in enumerate(qds):  # links, not candidates
            sel = np.flatnonzero(k == i)
            s[sel] = qd.sample(g, len(sel))
        qm = config.sample(g, n)
        if params.couple_joints:
            qm = hand.apply_coupling(qm)
        w0 = np.concatenate([np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)), qm], axis=1)
        T_wrist_link = fk(hand, w0)[np.arange(n), np.asarray(li)[k]]
        T_world_wrist = s @ invert(T_wrist_link)
        pos.append(T_world_wrist[:, :3, 3])
        R.append(T_world_wrist[:, :3, :3])
        q.append(qm)
    pos, R, q = np.concatenate(pos), np.concatenate(R), np.concatenate(q)
    mid = np.repeat(np.arange(len(models)), [max(a, b) for a, b in zip(starts, keeps, strict=True)])
    pts, owner = hand_pts if hand_pts is not None else (None, None)
    configs = [c for c, _, _ in models]
    approach = params.approach_distance if params.approach_table else 0.0
    energy = _Energy(hand, configs, [qds for _, qds, _ in models], link_idx,
                     grid if pts is not None else None, pts, owner, approach)  # fmt: skip
    pairs = energy.pairs(mid)
    # (M, L) share of each link in its model's contact centroid (the rotation pivot).
    centroid = np.zeros((len(models), len(hand.links)))
    for m, li in enumerate(link_idx):
        centroid[m, li] = 1.0 / len(li)
    eps = params.query_tail_eps
    e, T = energy(mid, pairs, pos, R, q, eps)
    prune = {
        int(round(a * params.n_steps)): f
        for a, f in zip(params.prune_at, params.prune_keep, strict=True)
    }
    d = hand.n_joints
    for step in range(params.n_steps):  # steps; every candidate of every model in one batch
        if step in prune:
            keep = []
            for m in range(len(models)):  # ≤ 10 models
                idx = np.flatnonzero(mid == m)
                km = max(keeps[m], int(np.ceil(prune[step] * len(idx))))
                keep.append(idx[np.argsort(-e[idx], kind="stable")[:km]])
            best = np.concatenate(keep)
            pos, R, q, e, T, mid = pos[best], R[best], q[best], e[best], T[best], mid[best]
            pairs = energy.pairs(mid)
        scale = params.step_decay ** (step / max(params.n_steps - 1, 1))
        counts = np.bincount(mid, minlength=len(models))
        draws = [  # each model's draws from its own generator, in a single-model search's order
            (
                g.random(c) < 0.5,
                params.step_position * scale * g.standard_normal((c, 3)),
                params.step_rotation * scale * g.standard_normal((c, 3)),
                params.step_joints * scale * g.standard_normal((c, d)),
            )
            for g, c in zip(gens, counts, strict=True)
        ]
        wrist, dp, rot, dq = (np.concatenate(a) for a in zip(*draws, strict=True))
        Rd = _rodrigues(rot)
        pivot = np.einsum("nl,nli->ni", centroid[mid], T[..., :3, 3])
        pos_new = np.where(
            wrist[:, None], pivot + np.einsum("nij,nj->ni", Rd, pos - pivot) + dp, pos
        )
        R_new = np.where(wrist[:, None, None], Rd @ R, R)
        q_new = np.where(wrist[:, None], q, np.clip(q + dq, hand.lower, hand.upper))
        if params.couple_joints:
            q_new = hand.apply_coupling(q_new)
        e_new, T_new = energy(mid, pairs, pos_new, R_new, q_new, eps)
        up = e_new > e
        pos, R, q = (
            np.where(up[:, None], pos_new, pos),
            np.where(up[:, None, None], R_new, R),
            np.where(up[:, None], q_new, q),
        )
        e, T = np.where(up, e_new, e), np.where(up[:, None, None, None], T_new, T)
    if eps > 0:  # the survivors' exact energy ranks them and is what is returned
        e, _ = energy(mid, pairs, pos, R, q)
    clear = np.ones(len(mid), bool)
    if energy.approach is not None and params.approach_path_checks > 1:
        # The whole approach path: the energy's first-waypoint table term becomes the path's
        # worst pose before the grasp (the grasp pose's own term is in the penetration expert).
        table = energy.path_table(mid, pos, R, q, params.approach_path_checks)
        clear = np.all(table == 0.0, axis=0)
        e = e + table[:-1].min(axis=0) - table[0]
    out = []
    for m in range(len(models)):
        idx = np.flatnonzero(mid == m)
        # Clear paths first, each group best energy first (lexsort: last key is primary).
        best = idx[np.lexsort((-e[idx], ~clear[idx]))[: keeps[m]]]
        grasps = np.concatenate([pos[best], matrix_to_quat(R[best]), q[best]], axis=1)
        out.append(Candidates(grasps, e[best], clear[best]))
    return out
