"""How good is an EM? Its classification of stored trials, and GM order against GEA order.

Design (paper, sections "EM training methodology" and "Simulation results"): every grasp of the
selected store rows is scored by the EM on the view it was generated from, in that view's
camera frame, from the view's stored DDG depth PNG, exactly as the EM was trained
(:func:`ddg.em._store_source.store_source`). Labels: success → 1, failure and collided → 0
(the paper's DS1 totals count a table collision as a failed grasp).

- Classification at threshold 0.5: TP, FP, TN, FN, accuracy, sensitivity, specificity, F1
  (all rows, and again without the table-colliding ones, which the GM never proposes on a
  real robot's checked path).
- Per scene, the success of the first grasp in GM order (``gm_rank`` 0, the likelihood) and in
  EM order (highest score; ties keep GM order): the paper's "GM1 only" vs "GEA" comparison,
  with Fisher's exact test on the two 2 × 2 counts. Again "path-checked": choosing only among
  the grasps whose approach clears the table (the trial's precheck, which a robot that sees
  the table can run before it moves), so neither order is charged for a known collision.
- Success against rank: for rank r, the fraction of scenes whose r-th grasp succeeds in GM, EM
  and optimal (successes first) order, and precision@k over the first k.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from ddg.errors import DatasetError
from ddg.eval._gm_quality import fisher_p
from ddg.eval._ranking import order

__all__ = ["EMEvalReport", "classification", "em_evaluation", "plot_success_vs_rank", "roc_auc"]


@dataclasses.dataclass
class EMEvalReport:
    """Scores of every evaluated grasp and the figures computed from them.

    Attributes:
        grasp_id, scene_id, score, success, collided, gm_rank: (N,) per grasp.
        summary: classification, top-grasp comparison and curves, JSON-ready.
    """

    grasp_id: np.ndarray
    scene_id: np.ndarray
    score: np.ndarray
    success: np.ndarray
    collided: np.ndarray
    gm_rank: np.ndarray
    summary: dict

    def to_dict(self) -> dict:
        return dict(self.summary)


def classification(score: np.ndarray, success: np.ndarray, threshold: float = 0.5) -> dict:
    """Confusion counts and the usual rates of ``score >= threshold`` against ``success``."""
    pred = np.asarray(score) >= threshold
    y = np.asarray(success, bool)
    tp, fp = int((pred & y).sum()), int((pred & ~y).sum())
    tn, fn = int((~pred & ~y).sum()), int((~pred & y).sum())
    n = tp + fp + tn + fn

    def ratio(a, b):
        return float(a / b) if b else float("nan")

    sens, spec, prec = ratio(tp, tp + fn), ratio(tn, tn + fp), ratio(tp, tp + fp)
    return {
        "n": n,
        "tp": tp,
        "fp": fp,
        "tn": tn,
        "fn": fn,
        "accuracy": ratio(tp + tn, n),
        "balanced_accuracy": 0.5 * (sens + spec),
        "sensitivity": sens,
        "specificity": spec,
        "precision": prec,
        "f1": ratio(2 * tp, 2 * tp + fp + fn),
        "base_rate": ratio(tp + fn, n),
        "roc_auc": roc_auc(score, y),
    }


def roc_auc(score: np.ndarray, success: np.ndarray) -> float:
    """Area under the ROC curve: the chance that a random success outscores a random failure
    (ties count half; Mann-Whitney U). NaN when one class is absent."""
    from scipy.stats import rankdata

    y = np.asarray(success, bool)
    n_pos, n_neg = int(y.sum()), int((~y).sum())
    if not n_pos or not n_neg:
        return float("nan")
    r = rankdata(np.asarray(score, np.float64))
    return float((r[y].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def _groups(keys: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Sorted unique keys and, for each, the indices (ascending) of the rows holding it: one
    sort for all groups, not one scan of every row per group."""
    uniq, inv = np.unique(keys, return_inverse=True)
    order_ = np.argsort(inv, kind="stable")
    return uniq, np.split(order_, np.cumsum(np.bincount(inv, minlength=len(uniq)))[:-1])


def _scene_orders(scene_id, score, gm_rank, success, k_max):
    """Per scene: success of the grasp at each rank (S, k_max; NaN past the scene's grasps)
    in GM, EM and optimal order."""
    scenes, groups = _groups(scene_id)
    out = {k: np.full((len(scenes), k_max), np.nan) for k in ("GM", "EM", "optimal")}
    for i, sel in enumerate(groups):
        sel = sel[np.argsort(gm_rank[sel], kind="stable")]  # GM order; ties in EM order keep it
        y = success[sel].astype(np.float64)
        for name, o in (
            ("GM", np.arange(len(sel))),
            ("EM", order(score[sel])),
            ("optimal", order(y)),
        ):
            r = y[o][:k_max]
            out[name][i, : len(r)] = r
    return scenes, out


def em_evaluation(
    root: str | os.PathLike,
    scorer,
    where: str | None = "split = 'test'",
    k_max: int = 20,
    progress: bool = True,
) -> EMEvalReport:
    """Score the grasps of ``root`` matching ``where`` with ``scorer`` and evaluate it.

    Args:
        scorer: an :class:`ddg.em.EMRanker` (image features once per view, grasps batched).
        where: SQL filter on the grasp index (default: the test split).
        k_max: length of the success-vs-rank curves.
    """
    from tqdm.auto import tqdm

    from ddg.data import Dataset
    from ddg.em._store_source import paired_rows, store_view_input

    cols = ["grasp_id", "scene_id", "view_id", "grasp_type", "outcome", "gm_rank"]
    with Dataset.open(root) as ds:
        t = ds.grasps(where=where, columns=cols, order_by="grasp_id").to_pydict()
        if not t["grasp_id"]:
            raise DatasetError(f"{root}: no grasps match {where!r}; nothing to evaluate")
        gid = np.asarray(t["grasp_id"], np.int64)
        sid = np.asarray(t["scene_id"], dtype=object).astype(str)
        vid = np.asarray(t["view_id"], np.int64)
        gtype = np.asarray(t["grasp_type"], np.int64)
        outcome = np.asarray(t["outcome"], dtype=object).astype(str)
        gm_rank = np.asarray(t["gm_rank"], np.int64)
        score = np.full(len(gid), np.nan, np.float64)
        scenes, groups = _groups(sid)
        for s, sel in tqdm(zip(scenes, groups, strict=True), total=len(scenes), desc="eval-em",
                           unit="scene", disable=not progress):  # fmt: skip
            a = ds.scene_arrays(str(s))
            g_rows, v_rows = paired_rows(a, gid[sel], vid[sel])
            for k in np.unique(v_rows):  # one image pass per view
                on = v_rows == k
                view = scorer.image_features(store_view_input(scorer, a, int(k)))
                traj = a["traj_cam"][g_rows[on]]
                score[sel[on]] = scorer.score(view, traj, gtype[sel[on]])
    success = outcome == "success"
    collided = outcome == "collided"
    summary = _summarise(sid, score, gm_rank, success, collided, k_max)
    summary["where"] = where
    summary["data"] = str(Path(root))
    return EMEvalReport(gid, sid, score, success, collided, gm_rank, summary)


def _top(by_rank: dict, n: int) -> dict:
    top = {k: int(np.nansum(v[:, 0])) for k, v in by_rank.items()}
    return {
        "gm_successes": top["GM"],
        "em_successes": top["EM"],
        "optimal_successes": top["optimal"],
        "scenes": n,
        "gm_rate": top["GM"] / n if n else float("nan"),
        "em_rate": top["EM"] / n if n else float("nan"),
        "optimal_rate": top["optimal"] / n if n else float("nan"),
        "fisher_p": fisher_p(top["EM"], n, top["GM"], n),
    }


def _summarise(sid, score, gm_rank, success, collided, k_max) -> dict:
    scenes, by_rank = _scene_orders(sid, score, gm_rank, success, k_max)
    free = ~collided
    scenes_f, by_rank_f = _scene_orders(sid[free], score[free], gm_rank[free], success[free], k_max)

    def curve(m):
        with np.errstate(invalid="ignore"):
            at = np.nanmean(m, axis=0)
            prec = np.nanmean(np.nancumsum(m, 1) / np.arange(1, m.shape[1] + 1), axis=0)
        return {"success_at_rank": at.tolist(), "precision_at_k": prec.tolist()}

    return {
        "grasps": int(len(score)),
        "scenes": len(scenes),
        "classification": classification(score, success),
        "classification_without_collided": classification(score[free], success[free]),
        "top_grasp": _top(by_rank, len(scenes)),
        "top_grasp_path_checked": _top(by_rank_f, len(scenes_f)),
        "curves": {k: curve(v) for k, v in by_rank.items()},
    }


def plot_success_vs_rank(report: EMEvalReport, path: str | os.PathLike) -> Path:
    """Write the success-vs-rank and precision@k curves (GM, EM, optimal) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = report.summary["curves"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    styles = {"GM": ("tab:blue", "GM1 likelihood"), "EM": ("tab:orange", "EM score"),
              "optimal": ("0.5", "optimal (successes first)")}  # fmt: skip
    for ax, key, title in (
        (axes[0], "success_at_rank", "success of the grasp at rank r"),
        (axes[1], "precision_at_k", "precision@k (successes among the top k)"),
    ):
        for name, (color, label) in styles.items():
            y = np.asarray(curves[name][key], np.float64)
            ax.plot(np.arange(1, len(y) + 1), y, "-o", ms=3, color=color, label=label)
        ax.set_xlabel("rank r" if key == "success_at_rank" else "k")
        ax.set_ylim(0, 1)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    s = report.summary
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"{s['scenes']} scenes, {s['grasps']} grasps; top grasp GM {s['top_grasp']['gm_rate']:.0%}"
        f" vs EM {s['top_grasp']['em_rate']:.0%} (Fisher p = {s['top_grasp']['fisher_p']:.2g})",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
