"""Compare's curves and set scoring: precision@k and success at rank for every scorer on the open
scene and on the Browse filtered set, and the ranker's ROC and confusion matrix on that set.
:class:`CompareCurves` is part of :class:`~ddg_viz.panels.compare.ComparePanel`.

Design choices:

- Curves for every scorer (GM likelihood, each stored EM column, each checkpoint, optimal):
  the scene's from the candidates' scores (the checkpoints other than the ranker are scored in
  a background thread while side by side is on); the set's from :func:`ddg.eval.filtered_sample`
  and :func:`ddg.eval.score_set` in a background thread, bounded to *Max scenes* hash-sampled
  scenes and cached for the whole server in the App's :class:`ddg.eval.SetScoreCache`
  (``App.set_scores``) per (filter, max scenes, scorer).
- ROC (with AUC) and confusion matrix at 0.5 of the ranker, if it is an EM, on the set's
  simulated grasps (:func:`ddg.eval.em_quality`).
"""

from __future__ import annotations

import threading

import numpy as np

from ddg.data import EM_SCORE_COLUMNS
from ddg.errors import DdgError
from ddg.eval import (
    OPTIMAL,
    checkpoint_scene_scorer,
    em_quality,
    ensemble_probability,
    rank_curves,
    score_set,
    set_rank_curves,
)
from ddg_viz._inputs import read_number
from ddg_viz._scorers import GM_LIKELIHOOD

K_MAX = 20
"""Ranks the curves run over."""
SET_SCENES = 8
"""Default bound on the filtered set's scenes a checkpoint scores (the demo store's 8)."""
MAX_SET_SCENES = 500
THRESHOLD = 0.5
PALETTE = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
GM_COLOUR, OPTIMAL_COLOUR = "#1f77b4", "#7f7f7f"


def stored_column(name: str) -> str | None:
    """The index column of a stored-EM scorer name ("EM1 (stored)" → "em1"), else None."""
    head, _, tail = name.partition(" ")
    return head.lower() if tail == "(stored)" and head.lower() in EM_SCORE_COLUMNS else None


class CompareCurves:
    """The Compare panel's curves, ROC and confusion, their widgets and their background
    scoring."""

    def _build_curves(self) -> None:
        """The two curve folders, where the panel calls this, and the curves' state."""
        with self.gui.add_folder("Curves · this scene"):
            self.gui_scene_status = self.gui.add_markdown("")
            self.gui_scene_prec = self._plot("precision@k · this scene", "precision@k")
            self.gui_scene_rank = self._plot("success at rank · this scene", "success")
        with self.gui.add_folder("Curves, ROC, confusion · Browse filtered set"):
            self.gui_set_status = self.gui.add_markdown("*Not computed yet.*")
            self.gui_max_scenes = self.gui.add_number(
                "Max scenes",
                SET_SCENES,
                min=1,
                max=MAX_SET_SCENES,
                step=1,
                hint="a checkpoint scores every grasp of these (hash-sampled) scenes",
            )
            self.gui_set_button = self.gui.add_button("Compute for the filtered set")
            self.gui_set_progress = self.gui.add_progress_bar(0.0, visible=False)
            self.gui_set_prec = self._plot("precision@k · filtered set", "precision@k")
            self.gui_set_rank = self._plot("success at rank · filtered set", "success")
            self.gui_roc = self.gui.add_uplot(
                (np.array([0.0, 1.0]), np.full(2, np.nan), np.array([0.0, 1.0])),
                (
                    {"label": "false positive rate"},
                    {"label": "EM", "stroke": PALETTE[0], "width": 2},
                    {"label": "chance", "stroke": OPTIMAL_COLOUR, "width": 1, "dash": [4, 4]},
                ),
                title="ROC · filtered set",
                scales={"x": {"time": False, "range": [0, 1]}, "y": {"range": [0, 1]}},
                axes=({"label": "false positive rate"}, {"label": "true positive rate"}),
                legend={"show": True, "live": False},
                padding=(14, 18, 0, 0),
                aspect=1.4,
            )
            self.gui_confusion = self.gui.add_html("")
        self.curves: dict[str, np.ndarray] = {}
        """The scene's precision@k by scorer name (and ``optimal``)."""
        self.rank_curves: dict = {}
        self.scene_scores: dict[str, np.ndarray] = {}
        self._scores_of = None  # the Candidates object scene_scores belong to
        self.set_sample = None
        self.set_curves: dict = {}
        self.set_quality: dict | None = None
        self._cancel = threading.Event()
        self._scene_worker: threading.Thread | None = None
        self._scene_worker_for = None
        self._set_worker: threading.Thread | None = None
        self._set_cancel = threading.Event()

        @self.gui_set_button.on_click
        def _(_e) -> None:
            self._in_use()
            self.s.guard("Filtered set", self.compute_set)

    def _plot(self, title: str, ylabel: str):
        names = self._names()
        return self.gui.add_uplot(
            (self._x_axis(), *[np.full(K_MAX, np.nan)] * (len(names) + 1)),
            self._series(names),
            title=title,
            scales={"x": {"time": False, "range": [1, K_MAX]}, "y": {"range": [0, 1]}},
            axes=({"label": "rank"}, {"label": ylabel}),
            legend={"show": True, "live": False},
            padding=(14, 18, 0, 0),
            aspect=1.5,
        )

    @staticmethod
    def _x_axis() -> np.ndarray:
        return np.arange(1, K_MAX + 1, dtype=np.float64)

    def _names(self) -> list[str]:
        return self.s.app.scorer_names()

    def _series(self, names: list[str]) -> tuple:
        current = self.s.ranking.scorer
        out = [{"label": "rank"}]
        k = 0
        for n in names:
            if n == GM_LIKELIHOOD:
                colour = GM_COLOUR
            else:
                colour, k = PALETTE[k % len(PALETTE)], k + 1
            out.append({"label": n, "stroke": colour, "width": 3 if n == current else 1.5})
        out.append({"label": OPTIMAL, "stroke": OPTIMAL_COLOUR, "width": 1.5, "dash": [5, 4]})
        return tuple(out)

    # -- scene curves ------------------------------------------------------------------------

    def _scene_score(self, name: str) -> np.ndarray | None:
        """A scorer's scores of the candidates without a checkpoint's image pass (None)."""
        c, r = self.s.candidates, self.s.ranking
        if name == r.scorer:
            return r.scores
        if name == GM_LIKELIHOOD:
            return np.asarray(c.likelihood, np.float64)
        sc = self.s.app.scorer(name)
        if sc.members:  # an ensemble: from its members' scores once they are known
            return _joint([self.scene_scores.get(m) for m in sc.members], sc.combine)
        if sc.ranker is not None:
            return None
        try:
            return np.asarray(sc.score(self.s.bundle, c), np.float64)
        except DdgError:  # e.g. no stored EM1 scores for live proposals
            return None

    def update_scene_curves(self) -> None:
        """The scene's curves for every scorer known now; the missing checkpoints are scored in
        the background while side by side is on."""
        c = self.s.candidates
        if c is not self._scores_of:
            self._cancel.set()
            self._cancel = threading.Event()
            self.scene_scores, self._scores_of = {}, c
        for n in self._names():
            if n not in self.scene_scores:
                v = self._scene_score(n)
                if v is not None:
                    self.scene_scores[n] = v
        self._draw_scene_curves()
        missing = [n for n in self._names() if n not in self.scene_scores]
        if missing and self.gui_side.value:
            self._score_scene_async(c, missing)
        elif missing:
            self.gui_scene_status.content = (
                f"Not scored on this scene yet: {', '.join(missing)} (scored while "
                "*Side by side in 3D* is on)."
            )

    def _draw_scene_curves(self) -> None:
        c = self.s.candidates
        names = self._names()
        scores = {n: self.scene_scores[n] for n in names if n in self.scene_scores}
        self.rank_curves = rank_curves(c.success, scores, K_MAX)
        self.curves = {n: v.precision_at_k for n, v in self.rank_curves.items()}
        self._fill(self.gui_scene_prec, self.gui_scene_rank, self.rank_curves, names)
        missing = [n for n in names if n not in scores]
        self.gui_scene_status.content = (
            f"{len(c)} candidates ({c.source})"
            + (
                f" · not scored yet: {', '.join(missing)}."
                if missing
                else " · every ranker scored."
            )
            + coincide(self.rank_curves)
        )

    def _fill(self, prec, rank, curves: dict, names: list[str]) -> None:
        nan = np.full(K_MAX, np.nan)
        series = self._series(names)
        keys = [*names, OPTIMAL]
        with self.s.api.atomic():
            for plot, attr in ((prec, "precision_at_k"), (rank, "success_at_rank")):
                if plot.series != series:
                    plot.series = series
                plot.data = (
                    self._x_axis(),
                    *[getattr(curves[n], attr) if n in curves else nan for n in keys],
                )

    def _score_scene_async(self, cands, names: list[str]) -> None:
        if self._scene_worker_for is cands and self._scene_worker.is_alive():
            return  # already scoring these candidates (an older worker's were cancelled)
        cancel, bundle = self._cancel, self.s.bundle

        def run() -> None:
            for n in names:
                if cancel.is_set():
                    return
                self.gui_scene_status.content = f"Scoring this scene with {n}…"
                v = self.s.guard(f"Score with {n}", self.s.app.scorer(n).score, bundle, cands)
                with self.s.lock:
                    if cancel.is_set() or cands is not self._scores_of:
                        return
                    if v is not None:
                        self.scene_scores[n] = np.asarray(v, np.float64)
                    self._draw_scene_curves()

        self._scene_worker = threading.Thread(target=run, daemon=True)
        self._scene_worker_for = cands
        self._scene_worker.start()

    # -- filtered set ------------------------------------------------------------------------

    def _set_spec(self, ds, sample, name: str):
        """A scorer's scores of the set: an array from the index, a SceneScorer, or None."""
        if name == GM_LIKELIHOOD:
            return sample.columns["likelihood"]
        col = stored_column(name)
        if col is not None:
            return sample.columns[col]
        sc = self.s.app.scorer(name)
        if sc.members:  # an ensemble: its members come first in the scorer list
            return _joint([self.s.app.set_scores.get(sample, m) for m in sc.members], sc.combine)
        return checkpoint_scene_scorer(ds, sc.ranker) if sc.ranker is not None else None

    def compute_set(self, wait: bool = False) -> threading.Thread:
        """Sample the Browse filter's scenes and score them with every ranker, in a background
        thread (``wait``: join it); curves, ROC and confusion appear as scores arrive."""
        from ddg.data import where_sql

        ds = self.s.app.require_dataset()
        where = self.s.panels["browse"].where()
        where_sql(where, ds.query.columns("grasps"))  # a bad filter fails here, on the page
        n = read_number(self.gui_max_scenes, "Max scenes", 1, MAX_SET_SCENES, integer=True)
        if self._set_worker is not None and self._set_worker.is_alive():
            self._set_cancel.set()
            self._set_worker.join(timeout=30)
        self._set_cancel = threading.Event()
        cancel = self._set_cancel
        self._set_worker = threading.Thread(
            target=lambda: self.s.guard("Filtered set", self._run_set, ds.root, where, n, cancel),
            daemon=True,
        )
        self._set_worker.start()
        if wait:
            self._set_worker.join()
        return self._set_worker

    def _run_set(self, root, where, n: int, cancel: threading.Event) -> None:
        from ddg.data import Dataset

        cache = self.s.app.set_scores
        bar = self.gui_set_progress
        bar.value, bar.visible = 0.0, True
        try:
            with Dataset.open(root) as ds:  # its own index connection: this is another thread
                sample = cache.sample(ds, where, n)
                self.set_sample = sample
                names = self._names()
                for k, name in enumerate(names):
                    if cancel.is_set():
                        return
                    if cache.get(sample, name) is None:
                        spec = self._set_spec(ds, sample, name)
                        if callable(spec):

                            def tick(done, total, k=k, name=name):
                                bar.value = 100.0 * (k + done / max(total, 1)) / len(names)
                                self.gui_set_status.content = (
                                    f"Scoring **{name}** on the filtered set: scene "
                                    f"{done} of {total}…"
                                )

                            spec = score_set(sample, spec, tick, cancel)
                        if spec is None:
                            continue
                        cache.put(sample, name, spec)
                    bar.value = 100.0 * (k + 1) / len(names)
                    with self.s.lock:
                        self.show_set(sample)
        finally:
            bar.visible = False

    def show_set(self, sample) -> None:
        """Draw the set's curves from the scores cached so far, and the ranker's ROC and
        confusion matrix when it is an EM with scores."""
        known = self.s.app.set_scores.known(sample)
        names = self._names()
        scores = {n: known[n] for n in names if n in known}
        self.set_curves = set_rank_curves(sample, scores, K_MAX)
        self._fill(self.gui_set_prec, self.gui_set_rank, self.set_curves, names)
        for plot, what in ((self.gui_set_prec, "precision@k"), (self.gui_set_rank, "success")):
            plot.title = f"{what} · {len(sample.scene_ids)} of {sample.n_scenes} scenes"
        missing = [n for n in names if n not in scores]
        current = self.s.panels["browse"].where()
        stale = "" if current == sample.where else " **The Browse filter changed: press Compute.**"
        self.gui_set_status.content = (
            f"{sample.describe()}."
            + (f" Not scored yet: {', '.join(missing)}." if missing else "")
            + coincide(self.set_curves)
            + stale
        )
        self.show_quality(sample, known)

    def show_quality(self, sample, known: dict) -> None:
        name = self.s.ranking.scorer
        if not self.s.app.is_em(name) or name not in known:
            self.set_quality = None
            why = "not an EM" if not self.s.app.is_em(name) else "not scored on this set yet"
            self.gui_confusion.content = (
                f'<div style="font-size:12px">ROC and confusion matrix: the ranker '
                f"<b>{name}</b> is {why}.</div>"
            )
            self.gui_roc.data = (np.array([0.0, 1.0]), np.full(2, np.nan), np.array([0.0, 1.0]))
            return
        q = em_quality(known[name], sample.success, THRESHOLD)
        self.set_quality = q
        fpr, tpr = q["fpr"], q["tpr"]
        ok = np.isfinite(fpr) & np.isfinite(tpr)
        x = fpr[ok] if ok.any() else np.array([0.0, 1.0])
        y = tpr[ok] if ok.any() else np.full(2, np.nan)
        with self.s.api.atomic():
            self.gui_roc.series = (
                {"label": "false positive rate"},
                {"label": f"{name} (AUC {q['roc_auc']:.3f})", "stroke": PALETTE[0], "width": 2},
                {"label": "chance", "stroke": OPTIMAL_COLOUR, "width": 1, "dash": [4, 4]},
            )
            self.gui_roc.data = (x, y, x.copy())
            self.gui_roc.title = f"ROC · {name} · {q['n']:,} simulated grasps"
        self.gui_confusion.content = confusion_html(name, q)


def coincide(curves: dict) -> str:
    """A note naming scorers whose curves are the same (one hides the other in the plot), e.g.
    a stored EM column written by a checkpoint that is also loaded."""
    names = [n for n in curves if n != OPTIMAL]
    same = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ca, cb = curves[a], curves[b]
            if all(
                np.allclose(getattr(ca, f), getattr(cb, f), equal_nan=True)
                for f in ("precision_at_k", "success_at_rank")
            ):
                same.append(f"{a} = {b}")
    return f" Same curves (drawn over each other): {'; '.join(same)}." if same else ""


def confusion_html(name: str, q: dict) -> str:
    """The 2 × 2 confusion matrix (rows: simulated outcome, columns: the EM's call at the
    threshold) and its accuracy, balanced accuracy and AUC, as HTML."""
    good, bad = "rgba(46,160,67,0.25)", "rgba(215,58,73,0.25)"

    def cell(label: str, n: int, bg: str) -> str:
        style = f"background:{bg};text-align:center;padding:3px"
        return f'<td style="{style}"><b>{n:,}</b> {label}</td>'

    def f(v: float) -> str:
        return "—" if not np.isfinite(v) else f"{v:.3f}"

    t = q["threshold"]
    return (
        '<div style="font-size:11px;line-height:15px;padding:0 8px">'
        f"<b>{name}</b> on {q['n']:,} simulated grasps, success called at score ≥ {t:g}"
        '<table style="width:100%;border-collapse:collapse;margin-top:3px">'
        "<tr><th></th><th>called success</th><th>called failure</th></tr>"
        f"<tr><th style='text-align:left'>simulated success</th>{cell('TP', q['tp'], good)}"
        f"{cell('FN', q['fn'], bad)}</tr>"
        f"<tr><th style='text-align:left'>simulated failure</th>{cell('FP', q['fp'], bad)}"
        f"{cell('TN', q['tn'], good)}</tr></table>"
        f"accuracy <b>{f(q['accuracy'])}</b> · balanced accuracy "
        f"<b>{f(q['balanced_accuracy'])}</b> · AUC <b>{f(q['roc_auc'])}</b> · "
        f"base rate {f(q['base_rate'])}</div>"
    )


def _joint(parts: list, combine: str) -> np.ndarray | None:
    """An ensemble's scores from its members' (None until every member's are known)."""
    return None if any(p is None for p in parts) else ensemble_probability(parts, combine)
