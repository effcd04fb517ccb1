"""Validation of a user's SQL filter (``--where``) and ordering over the index columns.

The filter is tokenised and rebuilt from an allow-list: column names (re-emitted quoted),
string and number literals, comparison / arithmetic / boolean operators, a few scalar
functions. Anything else — ``;``, comments, DDL/DML words, table functions such as
``read_csv`` — is rejected before DuckDB sees the text, so the filter cannot read files or
change anything.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

from ddg.errors import ConfigError

__all__ = ["FUNCTIONS", "KEYWORDS", "check_columns", "order_sql", "sql_literal", "where_sql"]

KEYWORDS = frozenset(
    "and or not in is null like ilike between true false case when then else end".split()
)
FUNCTIONS = frozenset(
    "abs lower upper length round floor ceil sqrt coalesce least greatest isnan isfinite "
    "starts_with ends_with contains".split()
)

_TOKEN = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<bad>--|/\*|\*/|;|::)
  | (?P<str>'(?:[^']|'')*')
  | (?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<qid>"[^"]+")
  | (?P<id>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op><=|>=|<>|!=|=|<|>|\+|-|\*|/|%|\(|\)|,)
    """,
    re.VERBOSE,
)


def sql_literal(value) -> str:
    """``value`` as a single-quoted SQL string literal (quotes doubled)."""
    return "'" + str(value).replace("'", "''") + "'"


def _help(columns: Iterable[str]) -> str:
    return "valid columns: " + ", ".join(columns)


def check_columns(names: Sequence[str], columns: Sequence[str], what: str = "column") -> None:
    """Every name must be one of ``columns``; else one ConfigError listing them."""
    bad = [n for n in names if n not in columns]
    if bad:
        raise ConfigError(f"unknown {what} {', '.join(map(repr, bad))}; {_help(columns)}")


def where_sql(where: str | None, columns: Sequence[str]) -> str:
    """The validated filter rebuilt as SQL (columns quoted), or ``"TRUE"`` for none.

    Raises ConfigError naming the offending token and listing the valid columns.
    """
    if where is None or not where.strip():
        return "TRUE"
    valid = {c.lower(): c for c in columns}
    out: list[str] = []
    pos, depth = 0, 0
    tokens: list[tuple[str, str]] = []
    while pos < len(where):
        m = _TOKEN.match(where, pos)
        if m is None:
            raise ConfigError(
                f"--where has a character that is not allowed at {where[pos : pos + 10]!r}; "
                f"use column names, literals, comparisons, AND/OR/NOT; {_help(columns)}"
            )
        pos = m.end()
        if m.lastgroup != "ws":
            tokens.append((m.lastgroup or "", m.group()))
    for i, (kind, text) in enumerate(tokens):
        nxt = tokens[i + 1][1] if i + 1 < len(tokens) else ""
        if kind == "bad":
            raise ConfigError(f"--where may not contain {text!r}; {_help(columns)}")
        if kind in ("id", "qid"):
            name = text.strip('"') if kind == "qid" else text
            low = name.lower()
            if kind == "id" and low in KEYWORDS:
                out.append(low.upper())
            elif kind == "id" and low in FUNCTIONS and nxt == "(":
                out.append(low)
            elif low in valid:
                out.append(f'"{valid[low]}"')
            else:
                raise ConfigError(
                    f"--where names {name!r}, which is neither a column nor an allowed word "
                    f"(functions: {', '.join(sorted(FUNCTIONS))}); {_help(columns)}"
                )
            continue
        if text == "(":
            depth += 1
        elif text == ")":
            depth -= 1
            if depth < 0:
                raise ConfigError(f"--where has an unmatched ')': {where!r}; {_help(columns)}")
        out.append(text)
    if depth:
        raise ConfigError(f"--where has an unmatched '(': {where!r}; {_help(columns)}")
    return " ".join(out)


def order_sql(order_by: str | Sequence[str] | None, columns: Sequence[str]) -> str:
    """``"col [ASC|DESC], ..."`` validated against ``columns``; empty string for none."""
    if not order_by:
        return ""
    items = order_by.split(",") if isinstance(order_by, str) else list(order_by)
    parts = []
    for item in items:
        words = item.split()
        if (
            not words
            or len(words) > 2
            or (len(words) == 2 and words[1].lower() not in ("asc", "desc"))
        ):
            raise ConfigError(f"order_by item {item!r} must be 'column [asc|desc]'")
        check_columns([words[0]], columns, "order_by column")
        parts.append(f'"{words[0]}"' + (f" {words[1].upper()}" if len(words) == 2 else ""))
    return " ORDER BY " + ", ".join(parts)
