"""Grasp tuning with the EM as objective: gradient ascent GA1-GA3, simulated annealing SA1-SA3.

All tuners work on camera-frame waypoints (W, 7+D) and an objective f(grasp vectors (M, G))
→ (M,) success probability, usually ``ddg.em.EMRanker.objective(view)``; ``tune_top`` starts
from the EM's top-ranked candidate as the paper does. Every tuner takes ``progress`` (a callback
per scored iterate) and ``cancel`` (asked before each iteration); ``magnify`` and
``displacement`` make the sub-millimetre moves of the paper's step sizes visible and readable.
"""

from ddg.opt._collision import TableCollision
from ddg.opt._config import GA_METHODS, METHODS, SA_METHODS, GAConfig, SAConfig
from ddg.opt._ga import gradient_ascent
from ddg.opt._magnify import (
    MAGNIFICATIONS,
    Displacement,
    displacement,
    magnify,
    suggest_magnification,
)
from ddg.opt._progress import Progress
from ddg.opt._result import TuneResult
from ddg.opt._sa import perturb, simulated_annealing
from ddg.opt._tune import tune_top

__all__ = [
    "GA_METHODS",
    "MAGNIFICATIONS",
    "METHODS",
    "SA_METHODS",
    "Displacement",
    "GAConfig",
    "Progress",
    "SAConfig",
    "TableCollision",
    "TuneResult",
    "displacement",
    "gradient_ascent",
    "magnify",
    "perturb",
    "simulated_annealing",
    "suggest_magnification",
    "tune_top",
]
