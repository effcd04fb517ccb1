"""A ranking as static bar charts: the ranker's score per rank, coloured by trial outcome.

The bars are static, so the plot shows whichever timeline the viewer has active (a time series
on a ``rank`` timeline stayed empty until the user found the timeline menu: issue #18).

Entity paths: ``ranking/<name>`` (BarChart, score per rank, ranks 0..M−1 on the x axis) when
no outcome is known; else ``ranking/<name>/<outcome>`` for each outcome present ("success",
"failure", "collided", "unsimulated"), each holding the scores of its ranks and 0 elsewhere, in
the outcome's colour.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from ddg.errors import ConfigError
from ddg.record._style import OUTCOME_COLORS

__all__ = ["log_ranking"]

_SCORE_COLOR = (90, 120, 200, 255)


def log_ranking(
    rec: rr.RecordingStream,
    scores: np.ndarray,
    *,
    name: str = "gm",
    outcomes: Sequence[str | None] | None = None,
    root: str = "ranking",
) -> list[str]:
    """Log M scores (rank 0 first) and optional outcomes ("success" | "failure" | "collided"
    | None) as static bar charts; returns the entity paths written."""
    s = np.nan_to_num(np.asarray(scores, np.float64).ravel(), nan=0.0)
    ranks = np.arange(len(s), dtype=np.float64)
    if outcomes is None:
        rec.log(f"{root}/{name}", rr.BarChart(s, abscissa=ranks, color=_SCORE_COLOR), static=True)
        return [f"{root}/{name}"]
    if len(outcomes) != len(s):
        raise ConfigError(f"{len(s)} scores but {len(outcomes)} outcomes")
    labels = np.array([o if o is not None else "unsimulated" for o in outcomes])
    paths = []
    for label in ("success", "failure", "collided", "unsimulated"):
        mine = labels == label
        if not mine.any():
            continue
        color = OUTCOME_COLORS.get(None if label == "unsimulated" else label)
        path = f"{root}/{name}/{label}"
        rec.log(path, rr.BarChart(np.where(mine, s, 0.0), abscissa=ranks, color=color),
                static=True)  # fmt: skip
        paths.append(path)
    return paths
