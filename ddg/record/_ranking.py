"""A ranking as time series on the ``rank`` timeline: score and (when known) success per rank.

Entity paths: ``ranking/<name>`` (Scalars, the ranker's scores in rank order) and
``ranking/success`` (Scalars 1 / 0 per simulated outcome, points; collided counts as 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from ddg.errors import ConfigError

__all__ = ["RANK", "log_ranking"]

RANK = "rank"


def log_ranking(
    rec: rr.RecordingStream,
    scores: np.ndarray,
    *,
    name: str = "gm",
    outcomes: Sequence[str | None] | None = None,
    root: str = "ranking",
) -> None:
    """Log M scores (rank 0 first) and optional outcomes ("success" | "failure" | "collided"
    | None) on the ``rank`` timeline, one ``send_columns`` call each."""
    s = np.asarray(scores, np.float64).ravel()
    if outcomes is not None and len(outcomes) != len(s):
        raise ConfigError(f"{len(s)} scores but {len(outcomes)} outcomes")
    index = rr.TimeColumn(RANK, sequence=np.arange(len(s)))
    rec.log(f"{root}/{name}", rr.SeriesLines(names=f"{name} score"), static=True)
    rr.send_columns(f"{root}/{name}", indexes=[index], columns=rr.Scalars.columns(scalars=s),
                    recording=rec)  # fmt: skip
    if outcomes is None:
        return
    known = np.array([o is not None for o in outcomes])
    ok = np.array([float(o == "success") for o in outcomes])
    rec.log(f"{root}/success", rr.SeriesPoints(names="success", markers="circle",
            marker_sizes=3.0), static=True)  # fmt: skip
    rr.send_columns(
        f"{root}/success",
        indexes=[rr.TimeColumn(RANK, sequence=np.flatnonzero(known))],
        columns=rr.Scalars.columns(scalars=ok[known]),
        recording=rec,
    )
