"""The GEA evaluation's statistics and report: McNemar's exact test, dominance, table, figures.

Paper, section "Simulation Analysis": per variant the top grasp's successes and failures, the
success rate, the failures "as % of V1 fails", and for variants with an EM its confusion counts
at threshold 0.5 on fully labelled grasps; a partial-order dominance diagram of which success
rates differ significantly. The paper tests with Fisher's exact test; every variant here is
tried on the same cases, so the paired test is McNemar's (exact: a binomial test on the cases
where exactly one of the two succeeds), and the diagram uses it. Fisher's p is reported too.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

from ddg.eval._em_quality import classification, roc_auc
from ddg.eval._gm_quality import fisher_p
from ddg.eval._ranking import order, precision_at_k

__all__ = [
    "dominance_edges",
    "mcnemar_p",
    "pairwise_tests",
    "paper_cases",
    "plot_dominance",
    "plot_rank_curves",
    "rank_curves",
    "report_markdown",
    "summarise",
    "transitive_reduction",
    "variant_rows",
    "write_report",
]

ALPHA = 0.05


def mcnemar_p(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value of ``b`` cases where only A succeeds against ``c``
    where only B does: ``min(1, 2 · P[X ≤ min(b, c)])`` for X ~ Binomial(b + c, 1/2)."""
    from scipy.stats import binom

    b, c = int(b), int(c)
    if b < 0 or c < 0:
        raise ValueError(f"discordant counts must be >= 0; got {b}, {c}")
    if b + c == 0:
        return 1.0
    return float(min(1.0, 2.0 * binom.cdf(min(b, c), b + c, 0.5)))


def pairwise_tests(names, success) -> list[dict]:
    """Every pair (A, B) of variants on the same cases: successes, discordant counts (A only,
    B only), McNemar's exact p and Fisher's exact p. ``success`` is (V, N) bool."""
    s = np.asarray(success, bool)
    n = s.shape[1]
    out = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            b, c = int((s[i] & ~s[j]).sum()), int((~s[i] & s[j]).sum())
            out.append({"a": names[i], "b": names[j], "a_successes": int(s[i].sum()),
                        "b_successes": int(s[j].sum()), "a_only": b, "b_only": c,
                        "mcnemar_p": mcnemar_p(b, c),
                        "fisher_p": fisher_p(int(s[i].sum()), n, int(s[j].sum()), n)})  # fmt: skip
    return out


def dominance_edges(pairs: list[dict], alpha: float = ALPHA, test: str = "mcnemar_p") -> list:
    """``[winner, loser]`` for each pair whose ``test`` p-value is below ``alpha`` (the winner
    has more successes on the same cases)."""
    edges = []
    for p in pairs:
        if p[test] < alpha and p["a_successes"] != p["b_successes"]:
            win = p["a_successes"] > p["b_successes"]
            edges.append([p["a"], p["b"]] if win else [p["b"], p["a"]])
    return edges


def transitive_reduction(edges: list) -> list:
    """The edges not implied by a longer path of other edges (a Hasse diagram's arrows)."""
    succ: dict[str, set] = {}
    for a, b in edges:
        succ.setdefault(a, set()).add(b)

    def reachable(a, b, skip) -> bool:
        stack, seen = [x for x in succ.get(a, ()) if (a, x) != skip], set()
        while stack:
            x = stack.pop()
            if x == b:
                return True
            if x not in seen:
                seen.add(x)
                stack += list(succ.get(x, ()))
        return False

    return [[a, b] for a, b in edges if not reachable(a, b, (a, b))]


def variant_rows(names, labels, success, baseline: str | None = "V1") -> list[dict]:
    """Per variant: successes, failures, n, success rate and failures / the baseline's
    failures (the paper's "Fails as % of V1 fails"; NaN without a baseline or its failures)."""
    s = np.asarray(success, bool)
    n = s.shape[1]
    base = names.index(baseline) if baseline in names else None
    base_fail = n - int(s[base].sum()) if base is not None else 0
    rows = []
    for i, (name, label) in enumerate(zip(names, labels, strict=True)):
        k = int(s[i].sum())
        rows.append({"name": name, "label": label, "successes": k, "failures": n - k, "n": n,
                     "success_rate": k / n if n else math.nan,
                     "failures_left": (n - k) / base_fail if base_fail else math.nan})  # fmt: skip
    return rows


def rank_curves(success: list[np.ndarray], scores: dict[str, list[np.ndarray]]) -> dict:
    """Mean over fully simulated cases of the success of the grasp at rank r and of
    precision@k, in GM order (candidate index), each scorer's order and the optimal order."""
    k_max = max((len(y) for y in success), default=0)
    orders = {"GM": [np.arange(len(y)) for y in success]}
    orders.update({k: [order(s) for s in v] for k, v in scores.items()})
    orders["optimal"] = [order(y.astype(np.float64)) for y in success]
    out = {}
    for name, per_case in orders.items():
        at = np.full((len(success), k_max), np.nan)
        prec = np.full((len(success), k_max), np.nan)
        for c, (y, o) in enumerate(zip(success, per_case, strict=True)):
            at[c, : len(y)] = y[o]
            prec[c] = precision_at_k(y, o, k_max)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN ranks past short cases
            out[name] = {
                "success_at_rank": np.nanmean(at, 0).tolist() if len(at) else [],
                "precision_at_k": np.nanmean(prec, 0).tolist() if len(at) else [],
            }
    return out


def summarise(records: dict[int, dict], variants, config, scene_ids) -> dict:
    """The report of the recorded cases numbered below ``config.n_cases``."""
    cases = sorted((r for r in records.values() if "case" in r and r["case"] < config.n_cases),
                   key=lambda r: r["case"])  # fmt: skip
    last = cases[-1]["pos"] if cases else -1
    skipped = [{"scene": r["scene"], "reason": r["skipped"]}
               for p, r in sorted(records.items()) if "skipped" in r and p < last]  # fmt: skip
    names = [v.name for v in variants]
    labels = [v.label for v in variants]
    success = np.array([[c["picks"][v]["outcome"] == "success" for c in cases] for v in names],
                       bool).reshape(len(names), len(cases))  # fmt: skip
    rows = variant_rows(names, labels, success)
    full = [c for c in cases if c["full"]]
    y_full = [np.array([o == "success" for o in c["outcomes"]]) for c in full]
    y_all = np.concatenate(y_full) if y_full else np.zeros(0, bool)
    for row, v in zip(rows, variants, strict=True):
        row["outcomes"] = dict(Counter(c["picks"][v.name]["cause"] or c["picks"][v.name]["outcome"]
                                       for c in cases))  # fmt: skip
        row["tuned"] = v.refine is not None
        row["is_em"] = v.is_em
        row["classification"] = None
        if v.refine is None and v.gm is None and full:
            s = np.concatenate([np.asarray(c["scores"][v.name], np.float64) for c in full])
            row["classification"] = (classification(s, y_all) if v.is_em
                                     else {"n": len(s), "roc_auc": roc_auc(s, y_all)})  # fmt: skip
    pairs = pairwise_tests(names, success)
    edges = dominance_edges(pairs)
    ranked = {v.name: [np.asarray(c["scores"][v.name], np.float64) for c in full]
              for v in variants if v.refine is None and v.is_em and v.gm is None}  # fmt: skip
    n_cand = [c["n_candidates"] for c in cases]
    return {
        "n": len(cases),
        "n_requested": config.n_cases,
        "split": config.split,
        "seed": config.seed,
        "per_type": config.per_type,
        "hand": config.hand,
        "candidates_per_case": float(np.mean(n_cand)) if n_cand else math.nan,
        "scenes_tried": last + 1,
        "scenes_available": len(scene_ids),
        "skipped": skipped,
        "full_cases": len(full),
        "labelled_grasps": int(len(y_all)),
        "labelled_success_rate": float(y_all.mean()) if len(y_all) else math.nan,
        "optimal_full": {"successes": int(sum(y.any() for y in y_full)), "n": len(full)},
        "trials": int(
            sum(
                len(c["outcomes"])
                if c["full"]
                else c.get("trials", len({p["hash"] for p in c["picks"].values() if p["hash"]}))
                for c in cases
            )
        ),
        "variants": rows,
        "pairs": pairs,
        "dominance": {
            "test": "mcnemar_exact",
            "alpha": ALPHA,
            "edges": edges,
            "drawn": transitive_reduction(edges),
            "fisher_edges": dominance_edges(pairs, test="fisher_p"),
        },
        "curves": rank_curves(y_full, ranked),
        "paper_cases": paper_cases(cases, names, labels),
        "cases": [
            {
                "case": c["case"],
                "case_id": c["case_id"],
                "full": c["full"],
                **{v: c["picks"][v]["outcome"] for v in names},
            }
            for c in cases
        ],
    }


def paper_cases(cases: list[dict], names: list[str], labels: list[str]) -> dict | None:
    """The rates on the paper's test cases (a case counts for a variant when one of its own
    candidates succeeds, ``any_success``; ``GEAConfig.paper_cases``), and each pair's tests
    on the cases that count for both; None when the run did not look."""
    if not cases or any("any_success" not in p for c in cases for p in c["picks"].values()):
        return None
    ok = np.array([[c["picks"][v]["outcome"] == "success" for c in cases] for v in names], bool)
    kept = np.array([[c["picks"][v]["any_success"] for c in cases] for v in names], bool)
    rows = []
    for i, (name, label) in enumerate(zip(names, labels, strict=True)):
        n, k = int(kept[i].sum()), int((ok[i] & kept[i]).sum())
        rows.append({"name": name, "label": label, "successes": k, "n": n,
                     "success_rate": k / n if n else math.nan})  # fmt: skip
    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            both = kept[i] & kept[j]
            (p,) = pairwise_tests([names[i], names[j]], ok[[i, j]][:, both])
            a, b = rows[i], rows[j]  # the paper's test: each rate on its own cases
            own = fisher_p(a["successes"], a["n"], b["successes"], b["n"])
            pairs.append({**p, "n": int(both.sum()), "fisher_p_own_cases": own})
    return {"n_cases": len(cases), "variants": rows, "pairs": pairs}


def _fmt(x, pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if pct:
        return f"{100 * x:.1f} %"
    return f"{x:.3f}" if isinstance(x, float) else str(x)


def report_markdown(s: dict) -> str:
    """The report as markdown: the paper's results table, the paired tests, the figures."""
    full = s["full_cases"]
    lines = [
        f"# GEA evaluation: {s['n']} cases of {s['split']} objects",
        "",
        f"n = {s['n']} cases (a scene and one kept view each; {s['n_requested']} asked, "
        f"{len(s['skipped'])} scenes skipped), GM1 with {s['per_type']} grasps per type "
        f"({s['candidates_per_case'] or 0:.1f} candidates per case), hand {s['hand']}, seed "
        f"{s['seed']}. Each variant's top grasp is simulated; the first {full} cases simulate "
        f"every candidate ({s['labelled_grasps']} labelled grasps, "
        f"{_fmt(s['labelled_success_rate'], True)} successes; the best candidate succeeds in "
        f"{s['optimal_full']['successes']} of {full}). A table collision is a failure.",
        "",
        "| Variant | Method | Succs | Fails | n | Succ % | Fails as % of V1 fails "
        "| TP | FP | TN | FN | Accuracy | Bal. accuracy | ROC AUC |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
        "| ---: | ---: |",
    ]
    for r in s["variants"]:
        c = r["classification"] or {}
        cells = [c.get(k) for k in ("tp", "fp", "tn", "fn")]
        cells += [c.get("accuracy"), c.get("balanced_accuracy"), c.get("roc_auc")]
        lines.append(
            f"| {r['name']} | {r['label']} | {r['successes']} | {r['failures']} | {r['n']} | "
            f"{_fmt(r['success_rate'], True)} | {_fmt(r['failures_left'], True)} | "
            + " | ".join(_fmt(x) for x in cells)
            + " |"
        )
    lines += [
        "",
        f"Confusion counts at 0.5 and ROC AUC are over the {s['labelled_grasps']} grasps of the "
        f"{full} fully simulated cases (for GM1: the AUC of its likelihood; tuned variants: -).",
        "",
        f"## Paired tests (n = {s['n']})",
        "",
        "McNemar's exact test on the cases where exactly one of the two succeeds; Fisher's "
        "exact test on the two success counts, as the paper.",
        "",
        "| A | B | A succs | B succs | A only | B only | McNemar p | Fisher p |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for p in s["pairs"]:
        lines.append(
            f"| {p['a']} | {p['b']} | {p['a_successes']} | {p['b_successes']} | {p['a_only']} | "
            f"{p['b_only']} | {p['mcnemar_p']:.3g} | {p['fisher_p']:.3g} |"
        )
    edges = s["dominance"]["edges"]
    lines += [
        "",
        f"Significant at p < {s['dominance']['alpha']} (McNemar): "
        + (", ".join(f"{a} > {b}" for a, b in edges) or "none")
        + ".",
        "",
        "![dominance](dominance.png)",
        "",
        "![success vs rank](success_vs_rank.png)",
    ]
    if s.get("paper_cases"):
        lines += _paper_cases_markdown(s["paper_cases"])
    if s["skipped"]:
        lines += ["", "## Skipped scenes", ""]
        lines += [f"- {k['scene']}: {k['reason']}" for k in s["skipped"]]
    return "\n".join(lines) + "\n"


def _paper_cases_markdown(pc: dict) -> list[str]:
    lines = [
        "",
        "## The paper's test cases: scenes with a successful candidate",
        "",
        "The paper's test sets keep only scenes where at least one of the GM's grasps succeeds "
        "(its DS1 and DS2); here a case counts for a variant when one of its own candidates "
        f"succeeds (simulated in GM order until one does), of the {pc['n_cases']} cases above.",
        "",
        "| Variant | Method | Succs | n | Succ % |",
        "| --- | --- | ---: | ---: | ---: |",
    ]
    lines += [f"| {r['name']} | {r['label']} | {r['successes']} | {r['n']} | "
              f"{_fmt(r['success_rate'], True)} |" for r in pc["variants"]]  # fmt: skip
    lines += [
        "",
        "Paired on the n cases that count for both (McNemar); Fisher's test as the paper's, "
        "on each variant's own cases (the rates above):",
        "",
        "| A | B | n | A succs | B succs | A only | B only | McNemar p | Fisher p, own cases |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines += [f"| {p['a']} | {p['b']} | {p['n']} | {p['a_successes']} | {p['b_successes']} | "
              f"{p['a_only']} | {p['b_only']} | {p['mcnemar_p']:.3g} | "
              f"{p['fisher_p_own_cases']:.3g} |" for p in pc["pairs"]]  # fmt: skip
    return lines


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_dominance(s: dict, path: str | os.PathLike) -> Path:
    """Variants top to bottom by success rate; an arrow A → B where A beats B (McNemar exact,
    p < 0.05; arrows implied by a longer path are left out)."""
    plt = _plt()
    from matplotlib.patches import FancyArrowPatch

    rows = sorted(s["variants"], key=lambda r: (-_nan0(r["success_rate"]), r["name"]))
    y = {r["name"]: -i for i, r in enumerate(rows)}
    fig, ax = plt.subplots(figsize=(6.5, 1.4 + 0.7 * len(rows)), dpi=110)
    for r in rows:
        ax.plot(0, y[r["name"]], "o", ms=10, color="tab:blue", zorder=3)
        ax.text(-0.08, y[r["name"]], f"{r['name']}  {r['label']}  {_fmt(r['success_rate'], True)}",
                ha="right", va="center", fontsize=9)  # fmt: skip
    for a, b in s["dominance"]["drawn"]:
        gap = abs(y[a] - y[b])
        ax.add_patch(FancyArrowPatch((0, y[a]), (0, y[b]), arrowstyle="-|>", mutation_scale=12,
                                     connectionstyle=f"arc3,rad={-0.25 - 0.05 * gap}",
                                     shrinkA=8, shrinkB=8, color="0.2"))  # fmt: skip
    ax.set_xlim(-3.2, 0.9)
    ax.set_ylim(-len(rows) + 0.5, 0.5)
    ax.axis("off")
    none = "" if s["dominance"]["drawn"] else "\nno significant difference"
    ax.set_title(f"Dominance, n = {s['n']} cases: A → B where A beats B\n(McNemar exact test, "
                 f"p < 0.05; implied arrows omitted){none}", fontsize=10)  # fmt: skip
    fig.tight_layout()
    return _save(fig, path, plt)


def _nan0(x) -> float:
    return x if isinstance(x, float) and math.isfinite(x) else 0.0


def plot_rank_curves(s: dict, path: str | os.PathLike) -> Path:
    """Success of the grasp at rank r and precision@k on the fully simulated cases: GM1 order,
    each EM variant's order and the optimal order (the paper's success-vs-ranking figure)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
    label = {r["name"]: f"{r['name']} {r['label']}" for r in s["variants"]}
    panels = (("success_at_rank", "success of the grasp at rank r"),
              ("precision_at_k", "precision@k (successes in the top k)"))  # fmt: skip
    for ax, (key, title) in zip(axes, panels, strict=True):
        palette = iter(("tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                        "tab:pink", "tab:olive", "tab:cyan"))  # fmt: skip
        for name, c in s["curves"].items():
            y = np.asarray(c[key], np.float64)
            style = {"GM": ("tab:blue", "GM1 likelihood"), "optimal": ("0.5", "optimal")}
            color, text = style.get(name) or (next(palette, None), label.get(name, name))
            ax.plot(np.arange(1, len(y) + 1), y, "-", lw=1.5, color=color, label=text)
        ax.set_xlabel("rank r" if key == "success_at_rank" else "k")
        ax.set_ylim(0, 1)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    if s["full_cases"]:
        axes[0].legend(fontsize=8)
    else:
        axes[0].text(0.5, 0.5, "no fully simulated case", ha="center", transform=axes[0].transAxes)
    fig.suptitle(f"{s['full_cases']} fully simulated cases, {s['labelled_grasps']} grasps "
                 f"(of n = {s['n']} cases)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    return _save(fig, path, plt)


def _save(fig, path, plt) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _json_clean(x):
    """NaN and infinities become null: report.json is strict JSON."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_clean(v) for v in x]
    if isinstance(x, np.generic):
        return _json_clean(x.item())
    return x


def write_report(summary: dict, out: str | os.PathLike) -> dict[str, str]:
    """Write report.json, report.md, dominance.png and success_vs_rank.png into ``out``."""
    out = Path(out)
    names = {"report_json": "report.json", "report_md": "report.md",
             "dominance": "dominance.png", "success_vs_rank": "success_vs_rank.png"}  # fmt: skip
    files = {k: out / v for k, v in names.items()}
    clean = _json_clean(summary)
    for key, text in (("report_json", json.dumps(clean, indent=2) + "\n"),
                      ("report_md", report_markdown(clean))):  # fmt: skip
        tmp = files[key].with_suffix(".tmp")
        tmp.write_text(text)
        os.replace(tmp, files[key])
    plot_dominance(clean, files["dominance"])
    plot_rank_curves(clean, files["success_vs_rank"])
    return {k: str(v) for k, v in files.items()}
