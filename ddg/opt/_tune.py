"""tune_top: rank candidates with the EM, then tune the top one with GA1-3 or SA1-3."""

from __future__ import annotations

import numpy as np

from ddg.errors import ConfigError, known
from ddg.opt._collision import TableCollision
from ddg.opt._config import GA_METHODS, METHODS, GAConfig, SAConfig
from ddg.opt._ga import gradient_ascent
from ddg.opt._progress import CancelFn, ProgressFn
from ddg.opt._result import TuneResult
from ddg.opt._sa import simulated_annealing

__all__ = ["tune_top"]


def tune_top(
    method: str,
    ranker,
    view_image,
    waypoints_cam: np.ndarray,
    grasp_types: np.ndarray,
    hand,
    T_world_cam: np.ndarray | None = None,
    collides=None,
    ga: GAConfig | None = None,
    sa: SAConfig | None = None,
    rng: np.random.Generator | int | None = 0,
    *,
    progress: ProgressFn | None = None,
    cancel: CancelFn | None = None,
) -> TuneResult:
    """Start from the EM's top-ranked candidate and tune it (the paper's V12-V17).

    Args:
        method: "ga1" … "ga3" or "sa1" … "sa3".
        ranker: an ``ddg.em.EMRanker``.
        view_image: the view's EM image (224, 224, 3) or its ViewFeatures.
        waypoints_cam: (M, W, 7+D) camera-frame candidates; grasp_types (M,) int.
        hand: the ``Hand`` (joint limits; FK for the default table check).
        T_world_cam: the view's camera → world transform; for SA without ``collides`` it builds
            the default TableCollision.
        progress, cancel: passed to the tuner (see :func:`gradient_ascent`).
    """
    if method not in METHODS:
        raise ConfigError(f"unknown tuning method {method!r}; known: {known(METHODS)}")
    w = np.asarray(waypoints_cam, dtype=np.float64)
    types = np.asarray(grasp_types, dtype=np.int64).reshape(-1)
    if w.ndim != 3 or len(types) != len(w) or not len(w):
        raise ConfigError(
            f"candidates {w.shape} and grasp_types {types.shape}: expected (M, W, 7+D) and "
            "(M,) with M > 0"
        )
    order, _ = ranker.rank(view_image, w, types)
    top = int(order[0])
    objective = ranker.objective(view_image)
    n_types = ranker.config.n_types
    if method in GA_METHODS:
        return gradient_ascent(
            objective,
            w[top],
            int(types[top]),
            hand,
            ga or GAConfig(method=method),
            n_types,
            progress=progress,
            cancel=cancel,
        )
    if collides is None and T_world_cam is not None:
        collides = TableCollision(hand, T_world_cam)
    if collides is None:
        raise ConfigError("SA needs collides=... or T_world_cam to reject table-colliding moves")
    cfg = sa or SAConfig(method=method)
    return simulated_annealing(
        objective,
        w[top],
        int(types[top]),
        hand,
        collides,
        cfg,
        rng,
        n_types,
        progress=progress,
        cancel=cancel,
    )
