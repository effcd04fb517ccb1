"""Plain functions behind ``ddg stats DIR`` and ``ddg query DIR --where ...`` (rows out)."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

from ddg.data._dataset import Dataset

__all__ = ["QUERY_COLUMNS", "query_grasps", "store_stats"]

QUERY_COLUMNS: tuple[str, ...] = (
    "grasp_id",
    "scene_id",
    "object_id",
    "class",
    "split",
    "gm",
    "grasp_type_name",
    "view_id",
    "likelihood",
    "gm_rank",
    "outcome",
    "cause",
)
"""The columns ``query_grasps`` returns unless told otherwise."""


def _clean(v):
    return None if isinstance(v, float) and math.isnan(v) else v


def query_grasps(
    root: str | os.PathLike,
    where: str | None = None,
    *,
    columns: Sequence[str] | None = QUERY_COLUMNS,
    limit: int | None = 100,
    offset: int = 0,
    order_by: str | None = "grasp_id",
) -> list[dict]:
    """Grasp rows of the store at ``root`` matching ``where`` (SQL over the grasps columns).

    JSON-ready dicts (NaN → None). A bad filter raises ConfigError listing the valid columns.
    """
    with Dataset.open(root) as ds:
        table = ds.grasps(where, columns, limit=limit, offset=offset, order_by=order_by)
    return [{k: _clean(v) for k, v in r.items()} for r in table.to_pylist()]


def store_stats(
    root: str | os.PathLike, group_by: Sequence[str] = ("gm", "split"), where: str | None = None
) -> list[dict]:
    """The statistics table of the store at ``root`` (see :func:`ddg.data.stats`)."""
    with Dataset.open(root) as ds:
        return ds.stats(group_by=group_by, where=where)
