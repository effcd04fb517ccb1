"""Grasp tuning with the EM as objective: gradient ascent GA1-GA3, simulated annealing SA1-SA3.

All tuners work on camera-frame waypoints (W, 7+D) and an objective f(grasp vectors (M, G))
→ (M,) success probability, usually ``ddg.em.EMRanker.objective(view)``; ``tune_top`` starts
from the EM's top-ranked candidate as the paper does.
"""

from ddg.opt._collision import TableCollision
from ddg.opt._config import GA_METHODS, METHODS, SA_METHODS, GAConfig, SAConfig
from ddg.opt._ga import gradient_ascent
from ddg.opt._result import TuneResult
from ddg.opt._sa import perturb, simulated_annealing
from ddg.opt._tune import tune_top

__all__ = [
    "GA_METHODS",
    "METHODS",
    "SA_METHODS",
    "GAConfig",
    "SAConfig",
    "TableCollision",
    "TuneResult",
    "gradient_ascent",
    "perturb",
    "simulated_annealing",
    "tune_top",
]
