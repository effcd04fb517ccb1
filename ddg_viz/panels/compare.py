"""Rank: pick a scorer (EM checkpoints, stored EM columns, GM likelihood); GM vs EM order
side by side with outcomes; precision@k (GM, EM, optimal) for the scene and the filtered set."""

from __future__ import annotations

import numpy as np

from ddg.eval import order, scene_curves, set_curves
from ddg_viz.panels._base import Panel

K_MAX = 10
_SERIES = (
    {"label": "k"},
    {"label": "GM", "stroke": "#1f77b4", "width": 2},
    {"label": "EM", "stroke": "#d62728", "width": 2},
    {"label": "optimal", "stroke": "#2ca02c", "width": 2, "dash": [4, 4]},
)
_SCALES = {"x": {"time": False, "range": [1, K_MAX]}, "y": {"range": [0, 1]}}


class ComparePanel(Panel):
    key, title, tab = "compare", "Compare", "Compare"

    def build(self) -> None:
        names = self.s.app.scorer_names()
        init = self.s.ranking.scorer if self.s.ranking.scorer in names else names[0]
        self.gui_scorer = self.gui.add_dropdown("Ranker", names, initial_value=init)
        self.gui_orders = self.gui.add_markdown("")
        self.gui_precision = self.gui.add_markdown("")
        x = np.arange(1, K_MAX + 1, dtype=np.float64)
        empty = np.full(K_MAX, np.nan)
        self.gui_scene_plot = self.gui.add_uplot(
            (x, empty, empty, empty),
            _SERIES,
            title="precision@k · this scene",
            scales=_SCALES,
            aspect=1.6,
        )
        self.gui_set_button = self.gui.add_button("precision@k · filtered set")
        self.gui_set_plot = self.gui.add_uplot(
            (x, empty, empty, empty),
            _SERIES,
            title="precision@k · filtered set",
            scales=_SCALES,
            aspect=1.6,
        )
        self.curves: dict = {}
        self.set_curves: dict = {}

        @self.gui_scorer.on_update
        def _(_e) -> None:
            if not self._quiet:
                self.s.guard("Re-rank", self.s.rerank, self.gui_scorer.value)

        self.gui_set_button.on_click(lambda _e: self.s.guard("Filtered set", self.compute_set))

    def refresh_scorers(self) -> None:
        with self.quiet():
            self.gui_scorer.options = self.s.app.scorer_names()

    def on_scene(self) -> None:
        self.on_rank()

    def on_rank(self) -> None:
        c, r = self.s.candidates, self.s.ranking
        if c is None or r.scores is None:
            return
        with self.quiet():
            if r.scorer in self.gui_scorer.options:
                self.gui_scorer.value = r.scorer
        gm_order = order(c.likelihood)[:K_MAX]
        em_order = order(r.scores)[:K_MAX]
        rows = [
            "| # | GM order | outcome | " + r.scorer + " order | outcome |",
            "|---|---|---|---|---|",
        ]
        for k, (a, b) in enumerate(zip(gm_order, em_order, strict=False)):
            rows.append(
                f"| {k} | {a} {c.type_name(a)} | {c.outcome[a] or '?'} | "
                f"{b} {c.type_name(b)} | {c.outcome[b] or '?'} |"
            )
        self.gui_orders.content = "\n".join(rows)
        self.curves = scene_curves(c.success, r.scores, c.likelihood, K_MAX)
        x = np.arange(1, K_MAX + 1, dtype=np.float64)
        self.gui_scene_plot.data = (x, self.curves["GM"], self.curves["EM"], self.curves["optimal"])

        def at(name, k):
            v = self.curves[name][k - 1]
            return "—" if not np.isfinite(v) else f"{v:.2f}"

        self.gui_precision.content = (
            "precision@k (scene) | k=1 | k=5 | k=10\n---|---|---|---\n"
            + "\n".join(
                f"{n} | {at(n, 1)} | {at(n, 5)} | {at(n, 10)}" for n in ("GM", "EM", "optimal")
            )
        )

    def compute_set(self) -> dict:
        """precision@k over the Browse filter: GM rank, the stored EM column, optimal."""
        ds = self.s.app.require_dataset()
        from ddg.data import where_sql

        cond = where_sql(self.s.panels["browse"].where(), ds.query.columns("grasps"))
        name = self.s.ranking.scorer
        col = name.split(" ")[0].lower() if name.endswith("(stored)") else None
        self.set_curves = set_curves(ds, cond, col, K_MAX)
        x = np.arange(1, K_MAX + 1, dtype=np.float64)
        em = self.set_curves.get("EM", np.full(K_MAX, np.nan))
        self.gui_set_plot.data = (x, self.set_curves["GM"], em, self.set_curves["optimal"])
        return self.set_curves
