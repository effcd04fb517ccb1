"""DuckDB queries over the committed Parquet shards of a store (filters pushed into the scan)."""

from __future__ import annotations

import threading
from collections.abc import Sequence

import duckdb
import pyarrow as pa

from ddg.data._layout import Layout
from ddg.data._schema import GRASPS_SCHEMA, SCENES_SCHEMA
from ddg.data._where import check_columns, order_sql, sql_literal, where_sql
from ddg.errors import ConfigError, DatasetError

__all__ = ["IndexQuery"]

_SCHEMAS = {"grasps": GRASPS_SCHEMA, "scenes": SCENES_SCHEMA}
_DUCK = {pa.float32(): "FLOAT", pa.float64(): "DOUBLE", pa.int8(): "TINYINT",
         pa.int16(): "SMALLINT", pa.int32(): "INTEGER", pa.int64(): "BIGINT",
         pa.string(): "VARCHAR", pa.bool_(): "BOOLEAN"}  # fmt: skip
"""DuckDB's names of the index schemas' column types (for columns an old shard lacks)."""


_FOOTER_CACHE = "SET GLOBAL parquet_metadata_cache = true"
"""DuckDB keeps each Parquet file's footer (schema, row-group statistics) after its first
read, so a query no longer re-reads and re-parses every file's footer: on a 2.4M-row index
this made a filtered table page 5.6× faster (102 → 18 ms). DuckDB checks a cached footer
against the file before using it; a compaction writes new files, and a shard rewritten under
its own name (``write_scores``) is read afresh, even within the same second (tested)."""


def _sql_list(paths: Sequence[str]) -> str:
    return "[" + ", ".join(sql_literal(p) for p in paths) + "]"


class IndexQuery:
    """Runs validated SELECTs over ``index/<kind>/*.parquet`` of the committed shards.

    The file list is taken afresh for every query, so a reader sees each shard the moment it
    is committed, and never an uncommitted or superseded one.

    Each thread queries through its own cursor of one in-memory DuckDB connection: a
    connection refuses a second call while one runs ("connection is busy"), and the viewer's
    pages query from their own threads at once.
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self._con: duckdb.DuckDBPyConnection | None = None
        self._local = threading.local()
        self._cursors: list[duckdb.DuckDBPyConnection] = []
        self._lock = threading.Lock()
        self._missing_cache: dict[tuple, tuple[str, ...]] = {}

    @property
    def con(self) -> duckdb.DuckDBPyConnection:
        """This thread's cursor (made on first use)."""
        cur = getattr(self._local, "cursor", None)
        if cur is None:
            with self._lock:
                if self._con is None:
                    self._con = duckdb.connect(":memory:")
                    self._con.execute(_FOOTER_CACHE)
                cur = self._con.cursor()
                self._cursors.append(cur)
            self._local.cursor = cur
        return cur

    def close(self) -> None:
        with self._lock:
            for cur in self._cursors:
                cur.close()
            self._cursors.clear()
            if self._con is not None:
                self._con.close()
                self._con = None
        self._local = threading.local()

    def files(self, kind: str, shards: Sequence[str] | None = None) -> list[str]:
        shards = self.layout.committed_shards() if shards is None else shards
        folder = self.layout.grasps_dir if kind == "grasps" else self.layout.scenes_dir
        return [str(folder / f"{s}.parquet") for s in shards]

    def columns(self, kind: str) -> tuple[str, ...]:
        return tuple(_SCHEMAS[kind].names)

    def _source(self, files: list[str], kind: str | None = None) -> str:
        src = f"read_parquet({_sql_list(files)}, union_by_name = true)"
        missing = self._missing(kind, files, src) if kind is not None else ()
        if not missing:
            return src
        # Columns added to the schema after these shards were written read as null.
        nulls = ", ".join(f'CAST(NULL AS {_DUCK[_SCHEMAS[kind].field(c).type]}) AS "{c}"'
                          for c in missing)  # fmt: skip
        return f"(SELECT *, {nulls} FROM {src})"

    def _missing(self, kind: str, files: list[str], src: str) -> tuple[str, ...]:
        """Schema columns none of ``files`` holds (cached per file list)."""
        key = (kind, tuple(files))
        hit = self._missing_cache.get(key)
        if hit is None:
            have = {r[0] for r in self.con.sql(f"DESCRIBE SELECT * FROM {src}").fetchall()}
            hit = tuple(c for c in _SCHEMAS[kind].names if c not in have)
            if len(self._missing_cache) > 64:
                self._missing_cache.clear()
            self._missing_cache[key] = hit
        return hit

    def _run(self, kind: str | tuple[str, ...], sql_of, params=None) -> pa.Table | None:
        """Run ``sql_of(source)`` (``sql_of(*sources)`` for a tuple of kinds, one listing of
        the shards for all, so a join sees one consistent set of committed shards)."""
        kinds = (kind,) if isinstance(kind, str) else tuple(kind)
        for attempt in (0, 1):
            shards = self.layout.committed_shards()
            files = [self.files(k, shards) for k in kinds]
            if not files[0]:
                return None
            try:
                sql = sql_of(*(self._source(f, k) for f, k in zip(files, kinds, strict=True)))
                return self.con.sql(sql, params=params).to_arrow_table()
            except duckdb.IOException as exc:
                # a compaction may have removed a member between listing and reading: list again
                if attempt:
                    raise DatasetError(
                        f"cannot read the {kind} index of {self.layout.root}: {exc}"
                    ) from exc
            except duckdb.Error as exc:
                raise ConfigError(f"query over the {kind} index failed: {exc}") from exc
        return None

    def select(
        self,
        kind: str,
        where: str | None = None,
        columns: Sequence[str] | None = None,
        limit: int | None = None,
        offset: int = 0,
        order_by: str | Sequence[str] | None = None,
        params: list | None = None,
        raw_where: str | None = None,
    ) -> pa.Table:
        """Rows of the ``kind`` index matching ``where`` (user SQL, validated) as a Table."""
        names = self.columns(kind)
        cols = list(names) if columns is None else list(columns)
        check_columns(cols, names)
        if limit is not None and (int(limit) < 0 or int(offset) < 0):
            raise ConfigError(f"limit and offset must be >= 0; got {limit}, {offset}")
        cond = raw_where if raw_where is not None else where_sql(where, names)
        tail = order_sql(order_by, names)
        if limit is not None:
            tail += f" LIMIT {int(limit)} OFFSET {int(offset)}"
        elif offset:
            tail += f" OFFSET {int(offset)}"
        select = ", ".join(f'"{c}"' for c in cols)
        table = self._run(
            kind, lambda src: f"SELECT {select} FROM {src} WHERE {cond}{tail}", params
        )
        schema = pa.schema([_SCHEMAS[kind].field(c) for c in cols])
        if table is None:
            return schema.empty_table()
        return table.cast(schema) if table.schema != schema else table

    def count(self, kind: str, where: str | None = None) -> int:
        cond = where_sql(where, self.columns(kind))
        table = self._run(kind, lambda src: f"SELECT count(*) AS n FROM {src} WHERE {cond}")
        return 0 if table is None else int(table.column(0)[0].as_py())

    def sql(self, kind: str | tuple[str, ...], sql_of, params=None) -> pa.Table | None:
        """Trusted SQL built by ddg itself; ``sql_of(source)`` receives the scan expression
        (one per kind when ``kind`` is a tuple, e.g. ``("grasps", "scenes")`` for a join)."""
        return self._run(kind, sql_of, params)
