"""The queries behind a grasp browser: filters as labelled conditions, one sorted table page
with its totals, outcome counts by class, the scenes of a filter, why a filter matches nothing,
and a CSV export.

Design choices:

* Every query runs in DuckDB over the Parquet index (filters pushed into the scan); nothing
  reads the whole index into Python. A page is ``ORDER BY <sort> NULLS LAST, grasp_id LIMIT n
  OFFSET k`` — the grasp id tie-break makes paging stable under any sort.
* A filter is a list of :class:`Condition` (a label a person reads, a validated SQL fragment),
  so an empty result can be explained condition by condition: :func:`explain_empty` counts
  each condition alone and each pair together in one scan and names the first that matches
  nothing, the first pair that never co-occurs, or an EM column without stored scores.
* Outcome counts by class and the filter's grand totals come from one grouped query (grouping
  sets); the number of scenes from the scenes query's window count, so a filter costs three
  scans: totals, scenes, page (four when it matches nothing).
* The free SQL box is validated by :func:`ddg.data.where_sql` (an allow-list: columns,
  literals, operators, a few functions) and then bound by DuckDB against an empty scan, so a
  bad filter is one :class:`~ddg.errors.ConfigError` before any result changes.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import pyarrow as pa
import pyarrow.csv as pacsv

from ddg.data._query import QUERY_COLUMNS
from ddg.data._schema import EM_SCORE_COLUMNS, GRASPS_SCHEMA
from ddg.data._where import sql_literal, where_sql
from ddg.errors import ConfigError

__all__ = [
    "ANY",
    "BROWSE_SORTS",
    "EM_COLUMNS",
    "EXPORT_LIMIT",
    "FILTER_COLUMNS",
    "BrowsePage",
    "BrowseResult",
    "BrowseTotals",
    "Condition",
    "CsvExport",
    "browse",
    "browse_conditions",
    "browse_page",
    "browse_scenes",
    "browse_totals",
    "check_sql",
    "conditions_where",
    "explain_empty",
    "export_csv",
    "stored_em_columns",
]

ANY = "(any)"
"""The value of a dropdown filter that does not filter."""
FILTER_COLUMNS = ("split", "class", "gm", "outcome", "cause", "grasp_type_name")
"""Grasps columns filtered by equality (one value each)."""
EM_COLUMNS = EM_SCORE_COLUMNS
"""Stored EM success probabilities (filled in after generation; may be all null)."""
BROWSE_SORTS: dict[str, str] = {
    "grasp id": "grasp_id",
    "scene": "scene_id",
    "class": "class",
    "grasp type": "grasp_type_name",
    "outcome": "outcome",
    "cause": "cause",
    "GM rank": "gm_rank",
    "EM1": "em1",
    "EM2": "em2",
    "EM3": "em3",
    "EMG": "emg",
}
"""Sort choices a person sees → the grasps column ordered by."""
EXPORT_LIMIT = 100_000
"""Most rows one CSV export holds (about 15 MB); a larger filter exports its first rows."""
TABLE_COLUMNS = ("grasp_id", "scene_id", "class", "grasp_type_name", "outcome", "cause", "gm_rank")
"""Columns of a table page (plus the stored EM columns)."""


@dataclass(frozen=True)
class Condition:
    """One filter condition: ``label`` for people, ``sql`` validated over the grasps columns;
    ``em`` names the EM column the condition needs values of (None: none)."""

    label: str
    sql: str
    em: str | None = None
    kind: str = "column"


@dataclass
class BrowseTotals:
    """Grasps, successes and per-class outcome counts of a filter."""

    grasps: int = 0
    success: int = 0
    by_class: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def classes(self) -> int:
        return len(self.by_class)


@dataclass
class BrowsePage:
    """One page of the table: ``rows`` (dicts), ``page`` 0-based, 1-based ``first``/``last``."""

    rows: list[dict]
    total: int
    page: int
    page_size: int
    sort: str
    descending: bool

    @property
    def n_pages(self) -> int:
        return max(1, math.ceil(self.total / self.page_size))

    @property
    def first(self) -> int:
        return self.page * self.page_size + 1 if self.rows else 0

    @property
    def last(self) -> int:
        return self.page * self.page_size + len(self.rows)

    def summary(self) -> str:
        """``"rows 41–60 of 2,398,239 · page 3 of 119,912"``."""
        if not self.total:
            return "no rows"
        return (
            f"rows {self.first:,}–{self.last:,} of {self.total:,} · "
            f"page {self.page + 1:,} of {self.n_pages:,}"
        )


@dataclass
class BrowseResult:
    """Everything a browser shows for one filter, sort and page."""

    conditions: list[Condition]
    where: str | None
    totals: BrowseTotals
    page: BrowsePage
    scenes: list[dict]
    n_scenes: int
    explanation: list[str]


def _em_condition(em: str) -> str:
    return f"{em} IS NOT NULL AND (({em} >= 0.5) <> (outcome = 'success'))"


def browse_conditions(filters: Mapping[str, str], columns: Sequence[str]) -> list[Condition]:
    """The filter dict as conditions, in a fixed order.

    Keys: the :data:`FILTER_COLUMNS` (a value, or :data:`ANY`), ``object_id`` (substring),
    ``disagree`` (``"EM1"``…: the stored EM score is on the other side of 0.5 from the label),
    ``sql`` (a WHERE clause over the grasps columns). Other keys are ignored. A bad SQL clause
    or an unknown EM name is a ConfigError naming it.
    """
    out = []
    for col in FILTER_COLUMNS:
        v = filters.get(col, ANY)
        if v and v != ANY:
            out.append(Condition(f"{col} = {v}", f'"{col}" = {sql_literal(v)}'))
    obj = str(filters.get("object_id", "") or "").strip()
    if obj:
        sql = f"contains(object_id, {sql_literal(obj)})"
        out.append(Condition(f"object_id contains {obj}", sql, kind="object"))
    em = str(filters.get("disagree", "") or "")
    if em and em != "(off)":
        if em.lower() not in EM_COLUMNS:
            raise ConfigError(
                f"EM ≠ label: unknown EM {em!r}; expected one of "
                + ", ".join(c.upper() for c in EM_COLUMNS)
            )
        out.append(Condition(f"{em.upper()} ≠ label", _em_condition(em.lower()), em.lower(), "em"))
    sql = str(filters.get("sql", "") or "").strip()
    if sql:
        try:
            checked = where_sql(sql, columns)
        except ConfigError as exc:
            raise ConfigError(f"SQL filter {sql!r} rejected: {exc}") from None
        ems = [c for c in EM_COLUMNS if f'"{c}"' in checked]
        out.append(Condition(f"SQL: {sql}", checked, ems[0] if ems else None, "sql"))
    return out


def conditions_where(conditions: Sequence[Condition]) -> str | None:
    """The conditions AND-ed as one SQL filter (None for none)."""
    return " AND ".join(f"({c.sql})" for c in conditions) or None


def stored_em_columns(ds) -> tuple[str, ...]:
    """The EM columns with at least one stored score, in order."""
    t = ds.query.sql(
        "grasps", lambda src: f"SELECT {', '.join(f'count({c})' for c in EM_COLUMNS)} FROM {src}"
    )
    if t is None:
        return ()
    counts = list(t.to_pylist()[0].values())
    return tuple(c for c, n in zip(EM_COLUMNS, counts, strict=True) if n)


def _no_progress_bar(ds) -> None:
    """DuckDB draws a progress bar on stderr for scans over ~2 s (deep pages of a big store);
    in a server that is log noise."""
    ds.query.con.execute("SET enable_progress_bar = false")


def _cond(ds, where: str | None) -> str:
    return where_sql(where, ds.query.columns("grasps"))


def check_sql(ds, condition: Condition) -> None:
    """Let DuckDB parse and bind a condition over an empty scan (syntax, names, types): no row
    is read. A failure is one ConfigError naming the condition and DuckDB's first line."""
    try:
        ds.query.sql(
            "grasps",
            lambda src: f"SELECT 1 FROM (SELECT * FROM {src} LIMIT 0) WHERE {condition.sql}",
        )
    except ConfigError as exc:
        why = str(exc).split("failed: ", 1)[-1].strip().splitlines()[0]
        what = f"SQL filter {condition.label[5:]!r}" if condition.kind == "sql" else condition.label
        raise ConfigError(f"{what} is not a valid filter: {why}") from None


def browse_totals(ds, where: str | None = None) -> BrowseTotals:
    """Grasps, successes and outcomes per class matching ``where``: one grouped query."""
    cond = _cond(ds, where)
    t = ds.query.sql(
        "grasps",
        lambda src: (
            f'SELECT "class", outcome, grouping("class") AS g, count(*) AS n FROM {src} '
            f'WHERE {cond} GROUP BY GROUPING SETS (("class", outcome), ())'
        ),
    )
    out = BrowseTotals()
    for r in t.to_pylist() if t is not None else []:
        if r["g"]:
            out.grasps = int(r["n"])
            continue
        per = out.by_class.setdefault(r["class"] or "?", {})
        per[r["outcome"]] = per.get(r["outcome"], 0) + int(r["n"])
        if r["outcome"] == "success":
            out.success += int(r["n"])
    return out


def _order(sort: str, descending: bool, columns: Sequence[str]) -> str:
    if sort not in columns:
        raise ConfigError(
            f"cannot sort by {sort!r}; sortable: {', '.join(sorted(set(BROWSE_SORTS.values())))}"
        )
    d = " DESC" if descending else ""
    tie = "" if sort == "grasp_id" else f', "grasp_id"{d}'
    return f'ORDER BY "{sort}"{d} NULLS LAST{tie}'


def _rows(ds, cols: Sequence[str], cond: str, order: str, limit: int, offset: int) -> pa.Table:
    """``SELECT cols WHERE cond ORDER BY … LIMIT … OFFSET …`` typed as the grasps schema."""
    select = ", ".join(f'"{c}"' for c in cols)
    tail = f"{order} LIMIT {int(limit)} OFFSET {int(offset)}"
    t = ds.query.sql("grasps", lambda src: f"SELECT {select} FROM {src} WHERE {cond} {tail}")
    schema = pa.schema([GRASPS_SCHEMA.field(c) for c in cols])
    if t is None:
        return schema.empty_table()
    return t.cast(schema) if t.schema != schema else t


def browse_page(
    ds,
    where: str | None = None,
    sort: str = "grasp_id",
    descending: bool = False,
    page: int = 0,
    page_size: int = 20,
    columns: Sequence[str] | None = None,
    total: int | None = None,
) -> BrowsePage:
    """One page (0-based ``page``) of the grasps matching ``where``, sorted by the grasps
    column ``sort``; ``total`` (the filter's count) is counted when not given. A page past the
    last one or a bad page size is a ConfigError."""
    names = ds.query.columns("grasps")
    cols = list(columns or TABLE_COLUMNS)
    if page_size < 1 or page_size > 10_000:
        raise ConfigError(f"page size must be 1 to 10,000; got {page_size}")
    cond = _cond(ds, where)
    order = _order(sort, descending, names)
    if total is None:
        total = ds.count(where)
    n_pages = max(1, math.ceil(total / page_size))
    if not 0 <= int(page) < n_pages:
        raise ConfigError(f"page {int(page) + 1} is out of range (expected 1 to {n_pages:,})")
    if total == 0:
        rows = []
    else:
        rows = _rows(ds, cols, cond, order, page_size, int(page) * page_size).to_pylist()
    return BrowsePage(rows, int(total), int(page), int(page_size), sort, bool(descending))


def browse_scenes(ds, where: str | None = None, limit: int = 200) -> tuple[list[dict], int]:
    """The first ``limit`` scenes (by id) with grasps matching ``where`` — ``scene_id``,
    ``class``, ``n`` (matching grasps), ``success`` (their success rate) — and how many
    scenes match in all (a window count over the same grouped scan)."""
    cond = _cond(ds, where)
    t = ds.query.sql(
        "grasps",
        lambda src: (
            f'SELECT scene_id, any_value("class") AS "class", count(*) AS n, '
            f"avg(CASE WHEN outcome = 'success' THEN 1.0 ELSE 0.0 END) AS success, "
            f"count(*) OVER () AS n_scenes FROM {src} WHERE {cond} GROUP BY scene_id "
            f"ORDER BY scene_id LIMIT {int(limit)}"
        ),
    )
    rows = t.to_pylist() if t is not None else []
    n_scenes = int(rows[0]["n_scenes"]) if rows else 0
    return [{k: r[k] for k in ("scene_id", "class", "n", "success")} for r in rows], n_scenes


def _q(label: str) -> str:
    return f"“{label}”"


def explain_empty(ds, conditions: Sequence[Condition]) -> list[str]:
    """Why the conditions together match no grasp, in one scan: an EM column a condition needs
    that has no stored scores; else each condition that alone matches nothing; else each pair
    that never co-occurs (with both counts); else that only all of them together exclude
    everything. Empty when they do match something."""
    conds = list(conditions)
    ems = sorted({c.em for c in conds if c.em})
    singles = [f"count(*) FILTER (WHERE {c.sql})" for c in conds]
    pairs = [
        (i, j, f"count(*) FILTER (WHERE ({a.sql}) AND ({b.sql}))")
        for i, a in enumerate(conds)
        for j, b in enumerate(conds)
        if i < j
    ]
    together = f"count(*) FILTER (WHERE {conditions_where(conds) or 'TRUE'})"
    aggs = [
        "count(*)",
        together,
        *singles,
        *(p for _, _, p in pairs),
        *(f"count({e})" for e in ems),
    ]
    sel = ", ".join(f"{a} AS a{k}" for k, a in enumerate(aggs))
    t = ds.query.sql("grasps", lambda src: f"SELECT {sel} FROM {src}")
    vals = [int(v or 0) for v in t.to_pylist()[0].values()] if t is not None else [0] * len(aggs)
    n_all, n_together = vals[0], vals[1]
    alone = vals[2 : 2 + len(conds)]
    both = vals[2 + len(conds) : 2 + len(conds) + len(pairs)]
    em_counts = dict(zip(ems, vals[2 + len(conds) + len(pairs) :], strict=True))
    if n_together:
        return []
    if n_all == 0:
        return ["the store has no grasps"]
    out = [
        f"{e.upper()} has no stored scores in this store (no grasp has a value in {e}), so "
        f"{', '.join(_q(c.label) for c in conds if c.em == e)} cannot match"
        for e in ems
        if em_counts[e] == 0
    ]
    out += [
        f"{_q(c.label)} alone matches none of the {n_all:,} grasps"
        for c, n in zip(conds, alone, strict=True)
        if n == 0 and not (c.em and em_counts[c.em] == 0)
    ]
    if out:
        return out
    out = [
        f"{_q(conds[i].label)} ({alone[i]:,} grasps) and {_q(conds[j].label)} ({alone[j]:,}) "
        f"never occur together"
        for (i, j, _), n in zip(pairs, both, strict=True)
        if n == 0
    ]
    if out:
        return out
    return [
        f"each condition matches grasps and every pair co-occurs, but all {len(conds)} together "
        f"match none"
    ]


def browse(
    ds,
    filters: Mapping[str, str],
    sort: str = "grasp_id",
    descending: bool = False,
    page: int = 0,
    page_size: int = 20,
    scene_limit: int = 200,
    em_columns: Sequence[str] | None = None,
) -> BrowseResult:
    """Validate ``filters`` (see :func:`browse_conditions`), then run totals, scenes, one table
    page and (when nothing matches) the explanation. Any error is raised before a result
    exists, so a caller that draws only results never shows half of a bad filter."""
    _no_progress_bar(ds)
    names = ds.query.columns("grasps")
    conds = browse_conditions(filters, names)
    where = conditions_where(conds)
    for c in conds:
        if c.kind == "sql":
            check_sql(ds, c)
    _order(sort, descending, names)
    ems = stored_em_columns(ds) if em_columns is None else tuple(em_columns)
    totals = browse_totals(ds, where)
    pg = browse_page(
        ds,
        where,
        sort,
        descending,
        page,
        page_size,
        columns=[*TABLE_COLUMNS, *ems],
        total=totals.grasps,
    )
    scenes, n_scenes = browse_scenes(ds, where, scene_limit)
    why = explain_empty(ds, conds) if totals.grasps == 0 else []
    return BrowseResult(conds, where, totals, pg, scenes, n_scenes, why)


@dataclass
class CsvExport:
    """A CSV export: ``data`` (UTF-8 bytes with a header row), ``rows`` written of ``total``."""

    data: bytes
    rows: int
    total: int
    limit: int

    @property
    def truncated(self) -> bool:
        return self.rows < self.total

    def message(self) -> str:
        if self.truncated:
            return (
                f"exported the first {self.rows:,} of {self.total:,} rows (an export is capped "
                f"at {self.limit:,}; narrow the filter for the rest)"
            )
        return f"exported all {self.rows:,} rows"


def export_csv(
    ds,
    where: str | None = None,
    sort: str = "grasp_id",
    descending: bool = False,
    limit: int = EXPORT_LIMIT,
    em_columns: Sequence[str] | None = None,
) -> CsvExport:
    """The grasps matching ``where`` in table order as CSV (the ``ddg query`` columns plus the
    stored EM columns), at most ``limit`` rows."""
    if limit < 1:
        raise ConfigError(f"export limit must be >= 1; got {limit}")
    _no_progress_bar(ds)
    names = ds.query.columns("grasps")
    ems = stored_em_columns(ds) if em_columns is None else tuple(em_columns)
    cols = [*QUERY_COLUMNS, *ems]
    cond = _cond(ds, where)
    order = _order(sort, descending, names)
    total = ds.count(where)
    t = _rows(ds, cols, cond, order, int(limit), 0)
    buf = io.BytesIO()
    pacsv.write_csv(t, buf)
    return CsvExport(buf.getvalue(), t.num_rows, total, int(limit))
