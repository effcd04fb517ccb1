"""Point lookups in the Parquet index without a SQL query: one row group read, found by the
row groups' min/max statistics of the key column.

A DuckDB point query on the compacted index costs 12–20 ms here (plan, scan set-up, the
decode of a whole 65k-row group); ``Dataset.grasp_arrays`` makes two. The index files are
sorted by ``grasp_id`` (grasps) and ``scene_index`` (scenes) and compaction writes small row
groups (``INDEX_ROW_GROUP``), so the row group holding a key is known from the footer alone
and reading it decodes a few thousand rows of the columns asked for.

Footers are cached per file (keyed by path, size and mtime: a rewritten shard is re-read). A
store of more than ``MAX_FILES`` index files (an uncompacted one: a file per scene) is left to
DuckDB, as is a file without statistics; :meth:`RowLocator.row` then answers ``NotImplemented``.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

__all__ = ["INDEX_ROW_GROUP", "MAX_FILES", "RowLocator"]

INDEX_ROW_GROUP = {"grasps": 4096, "scenes": 128}
"""Rows per row group of the index files compaction writes (scene rows hold every view's pose
and intrinsics, so fewer of them)."""
MAX_FILES = 256


@dataclass(frozen=True)
class _Footer:
    stamp: tuple[int, int]
    file: pq.ParquetFile
    lo: np.ndarray  # per row group, the key column's min
    hi: np.ndarray  # and max
    names: frozenset[str]


class RowLocator:
    """``row(kind, key_col, key, columns)``: the index row whose ``key_col`` equals ``key``."""

    def __init__(self, files_of) -> None:
        self._files_of = files_of  # kind -> list of the live index files
        self._footers: dict[tuple[str, str], _Footer | None] = {}
        self._lock = threading.Lock()

    def _footer(self, path: str, key_col: str) -> _Footer | None:
        st = os.stat(path)
        stamp = (st.st_size, st.st_mtime_ns)
        with self._lock:
            hit = self._footers.get((path, key_col))
        if hit is not None and hit.stamp == stamp:
            return hit
        f = pq.ParquetFile(path)
        md = f.metadata
        names = frozenset(f.schema_arrow.names)
        if key_col not in names:
            return None
        j = f.schema_arrow.get_field_index(key_col)
        lo, hi = [], []
        for i in range(md.num_row_groups):
            s = md.row_group(i).column(j).statistics
            if s is None or not s.has_min_max:
                return None
            lo.append(s.min)
            hi.append(s.max)
        footer = _Footer(stamp, f, np.asarray(lo), np.asarray(hi), names)
        with self._lock:
            if len(self._footers) > 4 * MAX_FILES:
                self._footers.clear()
            self._footers[(path, key_col)] = footer
        return footer

    def row(
        self,
        kind: str,
        key_col: str,
        key,
        columns: list[str],
        schema: pa.Schema,
        also: tuple[str, object] | None = None,
    ):
        """The first row (a dict of ``columns``, typed as ``schema``; a column the file lacks
        reads None) with ``key_col == key`` (and ``also[0] == also[1]``), None when there is
        none, ``NotImplemented`` when this store is DuckDB's to answer."""
        files = self._files_of(kind)
        if len(files) > MAX_FILES:
            return NotImplemented
        for path in files:
            try:
                footer = self._footer(path, key_col)
            except FileNotFoundError:  # a compaction replaced it since the listing
                return NotImplemented
            if footer is None:
                return NotImplemented
            for g in np.flatnonzero((footer.lo <= key) & (key <= footer.hi)):
                want = [c for c in dict.fromkeys([key_col, *columns, *(also[:1] if also else [])])
                        if c in footer.names]  # fmt: skip
                try:
                    t = footer.file.read_row_group(int(g), columns=want)
                except OSError:
                    return NotImplemented
                mask = pc.equal(t[key_col], pa.scalar(key, t.schema.field(key_col).type))
                if also is not None:
                    mask = pc.and_(mask, pc.equal(t[also[0]], also[1]))
                hits = np.flatnonzero(mask.to_numpy(zero_copy_only=False))
                if len(hits):
                    one = t.slice(int(hits[0]), 1)
                    return {
                        c: (
                            one[c].cast(schema.field(c).type)[0].as_py()
                            if c in one.column_names
                            else None
                        )
                        for c in columns
                    }
        return None
