"""Progress reports and cancellation shared by the tuners (for a viewer's bar and Cancel).

A tuner calls ``progress(Progress(...))`` once per scored iterate — iterate 0 (the start) first,
then after every iteration — and asks ``cancel()`` before starting each iteration, so a run
stops within one iteration of the request and returns the iterates done so far. Neither hook
draws random numbers or touches the iterates: with or without them a run's result is the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["CancelFn", "Progress", "ProgressFn", "report", "stop_requested"]


@dataclass(frozen=True)
class Progress:
    """One scored iterate of a running tuner."""

    iteration: int
    """Iterations done (0 = the start)."""
    total: int
    """Iterations configured (a run may end earlier: SA's patience rule, or ``cancel``)."""
    waypoints: np.ndarray
    """(W, 7+D) camera-frame iterate ``iteration`` (GA: the gradient step's result; SA: the
    current grasp). A copy: the callback may keep it."""
    score: float
    """EM success probability of ``waypoints``."""


ProgressFn = Callable[[Progress], None]
CancelFn = Callable[[], bool]


def report(progress: ProgressFn | None, k: int, total: int, w: np.ndarray, score: float) -> None:
    if progress is not None:
        progress(Progress(int(k), int(total), np.array(w, dtype=np.float64), float(score)))


def stop_requested(cancel: CancelFn | None) -> bool:
    return cancel is not None and bool(cancel())
