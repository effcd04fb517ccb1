"""The paper's table "Statistics of the simulated data sets", computed from the index.

Per group (default: generative model × split): # scenes; the top grasp's successes, failures
and success rate; all grasps' count, successes, failures and success rate.

Rules (the paper's): a scene's *top grasp* is its grasp of lowest ``gm_rank`` (0, the GM's
best; ties broken by grasp_id); scenes without grasps count in # scenes only. Every grasp that
is not a success is a failure — **collided grasps count as failures**, in the totals and for
the top grasp — and ``collided`` reports how many of the failures they are.
"""

from __future__ import annotations

from collections.abc import Sequence

from ddg.data._where import check_columns, where_sql
from ddg.errors import ConfigError

__all__ = ["STATS_COLUMNS", "format_stats", "stats"]

_GROUPABLE = ("gm", "split", "class", "object_id")
_SPLIT_ORDER = {"train": 0, "val": 1, "test": 2}
_SHORT = {"train": "Tr", "val": "V", "test": "Te"}

STATS_COLUMNS = (
    "name",
    "scenes",
    "top_succs",
    "top_fails",
    "top_pct",
    "grasps",
    "succs",
    "fails",
    "pct",
    "collided",
)


def _pct(a: int, n: int) -> float | None:
    return None if n == 0 else round(100.0 * a / n, 1)


def stats(ds, group_by: Sequence[str] = ("gm", "split"), where: str | None = None) -> list[dict]:
    """Rows of the statistics table, one per group (keys ``group_by`` + STATS_COLUMNS).

    ``ds`` is a :class:`ddg.data.Dataset`; ``where`` filters grasps and scenes alike, so it
    may use only columns both indexes have (gm, split, class, object_id, scene_id).
    """
    keys = list(group_by)
    check_columns(keys, _GROUPABLE, "group_by column")
    if not keys:
        raise ConfigError(f"group_by needs at least one of {', '.join(_GROUPABLE)}")
    cond = where_sql(where, _GROUPABLE + ("scene_id",))
    k = ", ".join(f'"{c}"' for c in keys)
    cols = f"{k}, scene_id, grasp_id, gm_rank, outcome"
    grasps = ds.query.sql(
        "grasps",
        lambda src: (
            f"""
        SELECT {k}, count(*) AS grasps,
               count(*) FILTER (WHERE outcome = 'success') AS succs,
               count(*) FILTER (WHERE outcome = 'collided') AS collided
        FROM {src} WHERE {cond} GROUP BY {k}"""
        ),
    )
    tops = ds.query.sql(
        "grasps",
        lambda src: (
            f"""
        WITH top AS (SELECT {cols} FROM {src} WHERE {cond} QUALIFY row_number() OVER
                     (PARTITION BY scene_id ORDER BY gm_rank, grasp_id) = 1)
        SELECT {k}, count(*) AS tops, count(*) FILTER (WHERE outcome = 'success') AS top_succs
        FROM top GROUP BY {k}"""
        ),
    )
    scenes = ds.query.sql(
        "scenes", lambda src: f"SELECT {k}, count(*) AS n FROM {src} WHERE {cond} GROUP BY {k}"
    )
    rows: dict[tuple, dict] = {}
    for r in [] if scenes is None else scenes.to_pylist():
        rows[tuple(r[c] for c in keys)] = {"scenes": r["n"]}
    for table in (grasps, tops):
        for r in [] if table is None else table.to_pylist():
            rows.setdefault(tuple(r[c] for c in keys), {"scenes": 0}).update(r)
    out = []
    for key, r in rows.items():
        n, s, tn, ts = (int(r.get(c) or 0) for c in ("grasps", "succs", "tops", "top_succs"))
        group = dict(zip(keys, key, strict=True))
        out.append(
            {
                **group,
                "name": _name(group),
                "scenes": int(r["scenes"]),
                "top_succs": ts,
                "top_fails": tn - ts,
                "top_pct": _pct(ts, tn),
                "grasps": n,
                "succs": s,
                "fails": n - s,
                "pct": _pct(s, n),
                "collided": int(r.get("collided") or 0),
            }
        )
    out.sort(
        key=lambda r: tuple(
            (_SPLIT_ORDER.get(r[c], 9), str(r[c])) if c == "split" else (0, str(r[c])) for c in keys
        )
    )
    return out


def _name(group: dict) -> str:
    """``DS1-Tr`` style names for gm × split rows (GM1 → DS1), else the joined key."""
    gm, split = group.get("gm"), group.get("split")
    if set(group) == {"gm", "split"} and gm and str(gm).upper().startswith("GM"):
        return f"DS{str(gm)[2:]}-{_SHORT.get(split, split)}"
    return "/".join(str(v) for v in group.values())


def format_stats(rows: Sequence[dict]) -> str:
    """The rows as an aligned text table in the paper's column order."""
    head = [
        "Data set",
        "# Scenes",
        "Top # succs",
        "Top # fails",
        "Top % succs",
        "Total grasps",
        "Total # succs",
        "Total # fails",
        "Total % succs",
        "(collided)",
    ]

    def pct(v):
        return "-" if v is None else f"{v:.1f}%"

    body = [
        [
            r["name"],
            f"{r['scenes']:,}",
            f"{r['top_succs']:,}",
            f"{r['top_fails']:,}",
            pct(r["top_pct"]),
            f"{r['grasps']:,}",
            f"{r['succs']:,}",
            f"{r['fails']:,}",
            pct(r["pct"]),
            f"{r['collided']:,}",
        ]
        for r in rows
    ]
    widths = [max(len(x) for x in col) for col in zip(head, *body, strict=True)]
    lines = [
        " | ".join(
            h.ljust(w) if i == 0 else h.rjust(w)
            for i, (h, w) in enumerate(zip(line, widths, strict=True))
        )
        for line in [head, *body]
    ]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)
