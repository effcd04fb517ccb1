"""Rank statistics: orders, ranks, precision@k and success-vs-rank curves (GM, EM, optimal).

``success`` arrays are 1 for a success, 0 otherwise, NaN when unknown (live proposals).
"""

from __future__ import annotations

import numpy as np


def order(scores: np.ndarray) -> np.ndarray:
    """Indices best first (higher score first, ties in input order)."""
    return np.argsort(-np.asarray(scores, np.float64), kind="stable")


def ranks(scores: np.ndarray) -> np.ndarray:
    """(M,) rank of each item, 0 = best."""
    out = np.empty(len(scores), np.int64)
    out[order(scores)] = np.arange(len(scores))
    return out


def precision_at_k(success: np.ndarray, ordering: np.ndarray, k_max: int) -> np.ndarray:
    """(k_max,) fraction of successes among the top k = 1..k_max of ``ordering``."""
    s = np.nan_to_num(np.asarray(success, np.float64)[ordering][:k_max])
    k = np.arange(1, len(s) + 1)
    out = np.cumsum(s) / k
    return np.pad(out, (0, k_max - len(out)), constant_values=np.nan)


def scene_curves(success: np.ndarray, scores: np.ndarray, likelihood: np.ndarray, k_max: int):
    """precision@k for GM order, EM order and the optimal (successes first) order."""
    s = np.nan_to_num(np.asarray(success, np.float64))
    return {
        "GM": precision_at_k(success, order(likelihood), k_max),
        "EM": precision_at_k(success, order(scores), k_max),
        "optimal": precision_at_k(success, order(s), k_max),
    }


def set_curves(ds, where_sql: str, em_column: str | None, k_max: int) -> dict[str, np.ndarray]:
    """precision@k over the filtered set: GM rank, a stored EM column's per-scene rank, optimal.

    One grouped query per curve over the index; ``where_sql`` is already validated SQL.
    """
    out = {}

    def by_rank(rank_expr: str) -> np.ndarray:
        t = ds.query.sql(
            "grasps",
            lambda src: (
                f"SELECT r, avg(CASE WHEN outcome = 'success' THEN 1.0 ELSE 0.0 END) AS p "
                f"FROM (SELECT outcome, {rank_expr} AS r FROM {src} WHERE {where_sql}) "
                f"WHERE r < {int(k_max)} GROUP BY r ORDER BY r"
            ),
        )
        p = np.full(k_max, np.nan)
        if t is not None and t.num_rows:
            r = np.asarray(t.column("r").to_pylist(), np.int64)
            p[r] = np.asarray(t.column("p").to_pylist(), np.float64)
        # mean success at rank r → precision@k as the running mean over ranks
        ok = np.isfinite(p)
        cum = np.cumsum(np.where(ok, p, 0.0)) / np.maximum(np.cumsum(ok), 1)
        return np.where(np.cumsum(ok) > 0, cum, np.nan)

    out["GM"] = by_rank('"gm_rank"')
    if em_column:
        out["EM"] = by_rank(
            f'row_number() OVER (PARTITION BY "scene_id" ORDER BY "{em_column}" DESC) - 1'
        )
    out["optimal"] = by_rank(
        "row_number() OVER (PARTITION BY \"scene_id\" ORDER BY (outcome = 'success') DESC) - 1"
    )
    return out
