"""TuneResult: the iterates of a tuner, their EM scores and the chosen grasp."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TuneResult"]


@dataclass(frozen=True)
class TuneResult:
    """What a tuner did, for the viewer to animate and for simulation to execute."""

    method: str
    """"ga1" … "sa3"."""
    waypoints: np.ndarray
    """(W, 7+D) float64 final camera-frame waypoints (GA: last iterate; SA: best found)."""
    grasp_type: int
    """Grasp-type index (unchanged by tuning)."""
    path: np.ndarray
    """(K+1, W, 7+D) float64 iterates, the start first (SA: the current grasp per iteration)."""
    scores: np.ndarray
    """(K+1,) float64 EM success probability of each iterate."""
    score: float
    """EM success probability of ``waypoints``."""
    accepted: np.ndarray
    """(K,) bool: the iteration moved the current grasp (GA: always)."""
    rejected_collisions: int = 0
    """SA perturbations refused because they hit the table."""
    stopped_early: bool = False
    """SA stopped by the no-improvement rule before its last iteration."""
    cancelled: bool = False
    """The caller's ``cancel`` stopped the run: ``path`` holds the iterates done so far."""

    @property
    def n_iterations(self) -> int:
        return len(self.path) - 1

    @property
    def start_score(self) -> float:
        return float(self.scores[0])
