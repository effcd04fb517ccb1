"""SA1-SA3: simulated annealing of the EM's success probability with table-collision rejection.

One iteration scores ``perturbations`` random moves of the current grasp in one batch; the
best collision-free move is accepted by the Metropolis rule at the iteration's temperature.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from ddg.em import grasp_vector
from ddg.geometry import as_generator
from ddg.opt._config import SAConfig
from ddg.opt._progress import CancelFn, ProgressFn, report, stop_requested
from ddg.opt._result import TuneResult
from ddg.opt._start import check_start, joint_limits

__all__ = ["perturb", "simulated_annealing"]


def perturb(
    w: np.ndarray,
    method: str,
    rng: np.random.Generator,
    sigma_position: float,
    sigma_scale: float,
    lower: np.ndarray,
    upper: np.ndarray,
) -> np.ndarray:
    """One random move of a (W, 7+D) trajectory.

    sa1/sa3: every waypoint position shifts by one N(0, sigma_position²·I) 3-vector (m).
    sa2/sa3: the final waypoint's joints scale by one N(1, sigma_scale²) factor (clamped to the
    limits); the first waypoint's joints stay; waypoints between are linearly interpolated.
    """
    w = w.copy()
    if method in ("sa1", "sa3"):
        w[:, :3] += rng.normal(0.0, sigma_position, 3)
    if method in ("sa2", "sa3"):
        q0 = w[0, 7:].copy()
        q1 = np.clip(w[-1, 7:] * rng.normal(1.0, sigma_scale), lower, upper)
        t = np.linspace(0.0, 1.0, len(w))[:, None]
        w[:, 7:] = np.clip(q0 + t * (q1 - q0), lower, upper)
    return w


def simulated_annealing(
    objective: Callable[[torch.Tensor], torch.Tensor],
    waypoints_cam: np.ndarray,
    grasp_type: int,
    hand,
    collides: Callable[[np.ndarray], bool] | None = None,
    config: SAConfig | None = None,
    rng: np.random.Generator | int | None = 0,
    n_types: int = 10,
    *,
    progress: ProgressFn | None = None,
    cancel: CancelFn | None = None,
) -> TuneResult:
    """Tune a grasp by simulated annealing on ``objective`` (e.g. ``EMRanker.objective(view)``).

    Args:
        objective: f(grasp vectors (M, G) float32) → (M,) success probability.
        waypoints_cam: (W, 7+D) camera-frame start, e.g. the EM's top-ranked grasp.
        grasp_type: the grasp-type index (not tuned).
        hand: a ``Hand`` or a (lower (D,), upper (D,)) pair for clamping joints.
        collides: ``collides(waypoints_cam (W, 7+D)) -> bool``; moves for which it is True
            are rejected (``ddg.opt.TableCollision`` is the default to build; None = no check).
        config: method and schedule (default SA3 with the paper's values).
        rng: seed or Generator; the same seed gives the same result.
        progress: called with a :class:`ddg.opt.Progress` for the start and after every
            iteration (the current grasp and its score).
        cancel: asked before every iteration; True stops the run (``cancelled`` set, the
            iterates so far kept, ``waypoints`` the best of them).

    Returns the current grasp after each iteration and its score; ``waypoints`` is the best
    grasp seen. Stops after ``patience`` iterations in a row without a better best.
    """
    config = config or SAConfig()
    rng = as_generator(rng)
    w = check_start(waypoints_cam)
    lo, hi = joint_limits(hand, w.shape[-1] - 7)

    @torch.no_grad()
    def score(ws: list[np.ndarray]) -> np.ndarray:
        g = torch.tensor(grasp_vector(np.stack(ws), grasp_type, n_types))
        return objective(g).double().cpu().numpy()

    cur, cur_s = w, float(score([w])[0])
    best, best_s = cur, cur_s
    path, scores, accepted = [cur], [cur_s], []
    temperature, stale, rejected, stopped, cancelled = config.temperature, 0, 0, False, False
    report(progress, 0, config.iterations, cur, cur_s)
    for it in range(config.iterations):
        if stop_requested(cancel):
            cancelled = True
            break
        moves = [
            perturb(cur, config.method, rng, config.sigma_position, config.sigma_scale, lo, hi)
            for _ in range(config.perturbations)
        ]
        free = [m for m in moves if collides is None or not collides(m)]
        rejected += len(moves) - len(free)
        took = False
        if free:
            s = score(free)
            k = int(np.argmax(s))
            delta = float(s[k]) - cur_s
            if delta > 0 or rng.random() < np.exp(delta / temperature):
                cur, cur_s, took = free[k], float(s[k]), True
        accepted.append(took)
        path.append(cur)
        scores.append(cur_s)
        report(progress, it + 1, config.iterations, cur, cur_s)
        if cur_s > best_s:
            best, best_s, stale = cur, cur_s, 0
        else:
            stale += 1
        temperature *= config.cooling
        if stale >= config.patience:
            stopped = it < config.iterations - 1
            break
    return TuneResult(
        method=config.method,
        waypoints=best,
        grasp_type=int(grasp_type),
        path=np.stack(path),
        scores=np.asarray(scores),
        score=best_s,
        accepted=np.asarray(accepted, bool),
        rejected_collisions=rejected,
        stopped_early=stopped,
        cancelled=cancelled,
    )
