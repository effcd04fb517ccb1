"""Writing EM scores into a store's grasp index (the ``em1``..``em3`` columns).

The index is append-only for rows; scores are the one thing filled in later. Each grasps
Parquet file that holds a scored row is rewritten whole to a temporary sibling and renamed over
the original (atomic on POSIX), so a reader sees the old file or the new one, never a mix, and
an interrupted write leaves the old file. Rows not named keep their value.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ddg.data import _layout as lay
from ddg.data._locate import INDEX_ROW_GROUP
from ddg.data._schema import EM_SCORE_COLUMNS
from ddg.errors import ConfigError, DatasetError

__all__ = ["SCORE_COLUMNS", "write_scores"]

SCORE_COLUMNS = EM_SCORE_COLUMNS
"""Index columns that hold EM success probabilities."""


def write_scores(root: str | os.PathLike, column: str, grasp_ids, scores) -> int:
    """Set ``column`` (em1, em2, em3 or emg) of the grasps ``grasp_ids`` (N,) to ``scores`` (N,).

    Returns the number of rows written. Grasp ids missing from the store are a DatasetError
    (nothing is written then).
    """
    if column not in SCORE_COLUMNS:
        raise ConfigError(f"score column {column!r} is not one of {', '.join(SCORE_COLUMNS)}")
    ids = np.asarray(grasp_ids, np.int64)
    vals = np.asarray(scores, np.float32)
    if ids.shape != vals.shape or ids.ndim != 1:
        raise ConfigError(f"grasp_ids {ids.shape} and scores {vals.shape} must be equal 1-D")
    layout = lay.Layout(Path(root))
    files = [layout.grasps_file(s) for s in layout.committed_shards()]
    # Plan every file first, write after: unknown ids must not leave a half-scored store.
    plans, found = [], 0
    for path in files:
        gid = pq.read_table(path, columns=["grasp_id"]).column("grasp_id").to_numpy()
        hit = np.isin(gid, ids)
        if hit.any():
            plans.append((path, gid, hit))
            found += int(hit.sum())
    if found != len(np.unique(ids)):
        raise DatasetError(
            f"{root}: {len(np.unique(ids)) - found} of the {len(ids)} grasp ids to score are not "
            "in the store"
        )
    order = np.argsort(ids, kind="stable")
    sorted_ids, sorted_vals = ids[order], vals[order]
    for path, gid, hit in plans:
        t = pq.read_table(path)
        if column not in t.schema.names:  # a shard written before the column existed
            t = t.append_column(pa.field(column, pa.float32()), pa.nulls(len(t), pa.float32()))
        old = t.column(column).to_numpy(zero_copy_only=False).astype(np.float32)
        old = np.where(pc.is_null(t.column(column)).to_numpy(zero_copy_only=False), np.nan, old)
        pos = np.searchsorted(sorted_ids, gid[hit])
        old[hit] = sorted_vals[pos]
        col = pa.array(old, type=pa.float32(), from_pandas=True)  # NaN → null
        t = t.set_column(t.schema.get_field_index(column), column, col)
        tmp = lay.tmp_name(path)
        pq.write_table(t, tmp, row_group_size=INDEX_ROW_GROUP["grasps"], compression="zstd")
        lay.commit_file(tmp, path)
    return found
