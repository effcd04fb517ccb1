"""The paper's evaluation: how often the chosen grasp succeeds in simulation, and significance."""

from ddg.eval._em_quality import (
    EMEvalReport,
    classification,
    em_evaluation,
    plot_success_vs_rank,
    roc_auc,
)
from ddg.eval._gm_quality import (
    GMQualityConfig,
    GMQualityReport,
    evaluation_scene_ids,
    gm_quality,
    random_baseline,
)
from ddg.eval._ranking import order, precision_at_k, ranks, scene_curves, set_curves

__all__ = [
    "EMEvalReport",
    "classification",
    "em_evaluation",
    "order",
    "plot_success_vs_rank",
    "precision_at_k",
    "ranks",
    "roc_auc",
    "scene_curves",
    "set_curves",
    "GMQualityConfig",
    "GMQualityReport",
    "evaluation_scene_ids",
    "gm_quality",
    "random_baseline",
]
