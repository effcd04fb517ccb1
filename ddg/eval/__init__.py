"""The paper's evaluation: how often the chosen grasp succeeds in simulation, and significance."""

from ddg.eval._em_quality import (
    EMEvalReport,
    classification,
    em_evaluation,
    plot_success_vs_rank,
    roc_auc,
)
from ddg.eval._gea import (
    CaseView,
    EMScorer,
    GEAConfig,
    GEAReport,
    RefinedGrasp,
    Variant,
    em_variant,
    gea_evaluation,
    gm_variant,
    tune_variant,
)
from ddg.eval._gea_stats import dominance_edges, mcnemar_p, pairwise_tests, variant_rows
from ddg.eval._gm_quality import (
    GMQualityConfig,
    GMQualityReport,
    evaluation_scene_ids,
    gm_quality,
    random_baseline,
)
from ddg.eval._ranking import order, precision_at_k, ranks, scene_curves, set_curves

__all__ = [
    "CaseView",
    "EMScorer",
    "GEAConfig",
    "GEAReport",
    "RefinedGrasp",
    "Variant",
    "dominance_edges",
    "em_variant",
    "gea_evaluation",
    "gm_variant",
    "mcnemar_p",
    "pairwise_tests",
    "tune_variant",
    "variant_rows",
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
