"""The paper's evaluation: how often the chosen grasp succeeds in simulation, and significance."""

from ddg.eval._gm_quality import (
    GMQualityConfig,
    GMQualityReport,
    evaluation_scene_ids,
    gm_quality,
    random_baseline,
)

__all__ = [
    "GMQualityConfig",
    "GMQualityReport",
    "evaluation_scene_ids",
    "gm_quality",
    "random_baseline",
]
