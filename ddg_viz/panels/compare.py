"""Compare: the GM's order against an EM's, on the open scene and on the Browse filtered set.

- *Ranker* is the session's ranking (``Session.rerank``), shared with the other workspaces.
- *Side by side in 3D*: two copies of the scene, each the view's partial cloud with one order's
  top k hands coloured by stored outcome and a 3D label, moved apart along the camera's right
  (:func:`ddg.eval.side_by_side_offsets`), the camera backed off to show both. While it is on,
  the Scene workspace's own hands and cloud are hidden; unticking restores them. viser tells
  the server nothing about which tab a page shows, so the box starts ticked when the layout
  opens on Compare and ticks itself when a Compare control is used.
- The ranks table is HTML with coloured outcome cells, sized for the 500 px panel. Under the
  GM likelihood there is no EM order, and the table says so instead of repeating the GM's.
- Curves for every scorer (GM likelihood, each stored EM column, each checkpoint, optimal):
  the scene's from the candidates' scores (the checkpoints other than the ranker are scored in
  a background thread while side by side is on); the set's from :func:`ddg.eval.filtered_sample`
  and :func:`ddg.eval.score_set` in a background thread, bounded to *Max scenes* hash-sampled
  scenes and cached for the whole server in a :class:`ddg.eval.SetScoreCache` per (filter,
  max scenes, scorer).
- ROC (with AUC) and confusion matrix at 0.5 of the ranker, if it is an EM, on the set's
  simulated grasps (:func:`ddg.eval.em_quality`).
"""

from __future__ import annotations

import threading
import weakref

import numpy as np

from ddg.errors import DdgError
from ddg.eval import (
    OPTIMAL,
    SetScoreCache,
    checkpoint_scene_scorer,
    em_quality,
    framing_distance,
    order,
    rank_curves,
    score_set,
    set_rank_curves,
    side_by_side_offsets,
)
from ddg_viz._colors import OUTCOME_RGB, outcome_rgb
from ddg_viz._defaults import PANEL_WIDTH
from ddg_viz._hands import posed_meshes
from ddg_viz._inputs import read_number
from ddg_viz._render import NO_SHADOWS
from ddg_viz._scorers import GM_LIKELIHOOD
from ddg_viz.panels._base import Panel

K_MAX = 20
"""Ranks the curves run over."""
MAX_K = 20
"""Most hands per ranker in 3D."""
SET_SCENES = 8
"""Default bound on the filtered set's scenes a checkpoint scores (the demo store's 8)."""
MAX_SET_SCENES = 500
THRESHOLD = 0.5
CLOUD_RGB = (125, 135, 155)
"""The copies' clouds are one neutral colour, so the hands' outcome colours stand out."""
PALETTE = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
GM_COLOUR, OPTIMAL_COLOUR = "#1f77b4", "#7f7f7f"
HELP = (
    "The GM likelihood's order against the <b>Ranker</b>'s. <i>Side by side in 3D</i> shows "
    "both top k in 3D, hands coloured by stored outcome "
    "(<b style='color:rgb{s}'>success</b>, <b style='color:rgb{f}'>failure</b>, "
    "<b style='color:rgb{c}'>collided</b>), and hides the <i>Scene</i> workspace's own hands "
    "and cloud until unticked."
).format(s=OUTCOME_RGB["success"], f=OUTCOME_RGB["failure"], c=OUTCOME_RGB["collided"])

_CACHES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""One SetScoreCache per App: every page of a server (and a reloaded page) reuses the scores."""


def set_cache(app) -> SetScoreCache:
    cache = _CACHES.get(app)
    if cache is None:
        cache = _CACHES.setdefault(app, SetScoreCache())
    return cache


def stored_column(name: str) -> str | None:
    """The index column of a stored-EM scorer name ("EM1 (stored)" → "em1"), else None."""
    head, _, tail = name.partition(" ")
    return head.lower() if tail == "(stored)" and head.lower() in ("em1", "em2", "em3") else None


class ComparePanel(Panel):
    key, title, tab = "compare", "Compare", "Compare"

    def build(self) -> None:
        app, lay = self.s.app, self.s.layout
        names = app.scorer_names()
        init = self.s.ranking.scorer if self.s.ranking.scorer in names else names[0]
        self.gui_help = self.gui.add_html(
            f'<div style="font-size:12px;line-height:16px;padding:2px 8px">{HELP}</div>'
        )
        self.gui_scorer = self.gui.add_dropdown("Ranker", names, initial_value=init)
        self.gui_k = self.gui.add_slider(
            "Hands per ranker", 1, MAX_K, 1, min(int(lay.top_k), MAX_K)
        )
        self.gui_side = self.gui.add_checkbox(
            "Side by side in 3D",
            bool(lay.open) and lay.open[0] == "compare",
            hint="two copies of the scene: GM top k and Ranker top k; hides the Scene's hands",
        )
        self.gui_summary = self.gui.add_markdown("")
        self.gui_table = self.gui.add_html("")
        x = np.arange(1, K_MAX + 1, dtype=np.float64)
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
        self._x = x
        self.curves: dict[str, np.ndarray] = {}
        """The scene's precision@k by scorer name (and ``optimal``)."""
        self.rank_curves: dict = {}
        self.scene_scores: dict[str, np.ndarray] = {}
        self._scores_of = None  # the Candidates object scene_scores belong to
        self.set_sample = None
        self.set_curves: dict = {}
        self.set_quality: dict | None = None
        self.copy_hands: dict[str, list] = {"gm": [], "em": []}
        self.copy_nodes: dict[str, object] = {}
        self.labels: dict[str, object] = {}
        self._hidden = False
        self._cancel = threading.Event()
        self._scene_worker: threading.Thread | None = None
        self._scene_worker_for = None
        self._set_worker: threading.Thread | None = None
        self._set_cancel = threading.Event()

        @self.gui_scorer.on_update
        def _(_e) -> None:
            if self._quiet:
                return
            self._in_use()
            self.s.guard("Re-rank", self.s.rerank, self.gui_scorer.value)

        @self.gui_k.on_update
        def _(_e) -> None:
            if not self._quiet:
                self.s.guard("Hands per ranker", self.on_rank)

        @self.gui_side.on_update
        def _(_e) -> None:
            if not self._quiet:
                self.s.guard("Side by side", self.set_side_by_side, self.gui_side.value)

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

    def refresh_scorers(self) -> None:
        with self.quiet():
            self.gui_scorer.options = self._names()

    def _in_use(self) -> None:
        """A Compare control was used: this workspace is in view, so side by side goes on."""
        if not self.gui_side.value:
            with self.quiet():
                self.gui_side.value = True
            self.s.guard("Side by side", self.set_side_by_side, True)

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self.on_rank()
        if self.gui_side.value:
            self._frame_after_open()

    def on_view(self) -> None:
        self.draw_side_by_side()

    def on_select(self) -> None:
        self._highlight()
        self._hide_scene(self.gui_side.value)
        self.gui_table.content = self.table_html()

    def on_rank(self) -> None:
        c, r = self.s.candidates, self.s.ranking
        if c is None or r.scores is None:
            return
        with self.quiet():
            if r.scorer in self.gui_scorer.options:
                self.gui_scorer.value = r.scorer
        self.gui_summary.content = self.summary()
        self.gui_table.content = self.table_html()
        self.update_scene_curves()
        self.draw_side_by_side()
        if self.set_sample is not None:
            self.show_set(self.set_sample)

    def close(self) -> None:
        self._cancel.set()
        self._set_cancel.set()

    # -- ranks table -------------------------------------------------------------------------

    def _orders(self, k: int) -> tuple[np.ndarray, np.ndarray | None]:
        c, r = self.s.candidates, self.s.ranking
        em = self.s.app.is_em(r.scorer)
        return order(c.likelihood)[:k], (order(r.scores)[:k] if em else None)

    def summary(self) -> str:
        c, r = self.s.candidates, self.s.ranking
        k = min(int(self.gui_k.value), len(c))
        gm, em = self._orders(k)
        y = np.nan_to_num(c.success)
        if em is None:
            return (
                f"The ranker is **{r.scorer}**, not an EM: there is no EM order to compare. "
                "Pick an EM (a checkpoint or a stored column) in *Ranker*."
            )
        return (
            f"Successes among the top {k}: GM **{int(y[gm].sum())}**, "
            f"{r.scorer} **{int(y[em].sum())}** (of {len(c)} candidates, "
            f"{int(y.sum())} successes)."
        )

    def table_html(self) -> str:
        """Rank, GM candidate (#, type, outcome) and EM candidate (#, type, score, outcome)."""
        c, r = self.s.candidates, self.s.ranking
        if c is None or r.scores is None:
            return ""
        k = min(int(self.gui_k.value), len(c))
        gm, em = self._orders(k)
        sel = self.s.selected

        def out_cell(i: int) -> str:
            o = c.outcome[i]
            rgb = OUTCOME_RGB.get(o, OUTCOME_RGB[None])
            return (
                f'<td style="background:rgb{rgb};color:#fff;text-align:center;overflow:hidden;'
                f'text-overflow:ellipsis">{o or "unsimulated"}</td>'
            )

        def cand(i: int) -> str:
            bold = "font-weight:700;" if sel is not None and int(i) == sel else ""
            name = c.type_name(i)
            clip = "overflow:hidden;text-overflow:ellipsis"  # narrow panels: no overlap
            return (
                f'<td style="{bold}">#{int(i)}</td>'
                f'<td style="{bold}{clip}" title="{name}">{name}</td>'
            )

        cols = ['<col style="width:34px">', '<col style="width:38px">', "<col>"]
        cols.append('<col style="width:62px">')
        head2 = "<th>rank</th><th>#</th><th>type</th><th>outcome</th>"
        group = f'<th></th><th colspan="3">{GM_LIKELIHOOD}</th>'
        if em is not None:
            cols += ['<col style="width:38px">', "<col>", '<col style="width:42px">']
            cols.append('<col style="width:62px">')
            head2 += "<th>#</th><th>type</th><th>score</th><th>outcome</th>"
            group += f'<th colspan="4">{r.scorer}</th>'
        rows = []
        for rank in range(k):
            a = int(gm[rank])
            row = f"<td>{rank + 1}</td>{cand(a)}{out_cell(a)}"
            if em is not None:
                b = int(em[rank])
                row += f'{cand(b)}<td style="overflow:hidden">{r.scores[b]:.2f}</td>{out_cell(b)}'
            rows.append(f"<tr>{row}</tr>")
        note = ""
        if em is None:
            note = (
                f'<div style="margin-top:4px">The ranker is <b>{r.scorer}</b>, not an EM: '
                "no EM column (it would repeat the GM's). Pick an EM in <i>Ranker</i>.</div>"
            )
        return (
            '<div style="font-size:11px;line-height:15px;padding:0 8px">'
            '<table style="width:100%;table-layout:fixed;border-collapse:collapse;'
            'white-space:nowrap">'
            f"<colgroup>{''.join(cols)}</colgroup>"
            f'<tr style="text-align:left">{group}</tr>'
            f'<tr style="text-align:left;border-bottom:1px solid #999">{head2}</tr>'
            f"{''.join(rows)}</table>{note}</div>"
        )

    # -- scene curves ------------------------------------------------------------------------

    def _scene_score(self, name: str) -> np.ndarray | None:
        """A scorer's scores of the candidates without a checkpoint's image pass (None)."""
        c, r = self.s.candidates, self.s.ranking
        if name == r.scorer:
            return r.scores
        if name == GM_LIKELIHOOD:
            return np.asarray(c.likelihood, np.float64)
        sc = self.s.app.scorer(name)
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

    # -- side by side in 3D ------------------------------------------------------------------

    def set_side_by_side(self, on: bool) -> None:
        with self.quiet():
            self.gui_side.value = bool(on)
        self.draw_side_by_side()
        if on:
            self.update_scene_curves()
            self.frame_pair()

    def _hide_scene(self, hide: bool) -> None:
        """Hide the Scene workspace's candidate hands, cloud, mesh and frustums (not the
        table), or put them back as its own checkboxes say; their redraws keep to it."""
        if not hide and not self._hidden:
            return
        for key in ("gm", "scene"):
            p = self.s.panels.get(key)
            if p is not None:
                p.set_visible(not hide)
        self._hidden = hide

    def _clear_copies(self) -> None:
        for name, h in self.copy_nodes.items():
            if "/" not in name:  # a copy's frame: removing it removes its cloud, hands, label
                h.remove()
        self.copy_hands = {"gm": [], "em": []}
        self.copy_nodes, self.labels = {}, {}

    def _view_dir(self) -> np.ndarray:
        cam = getattr(self.s.api, "camera", None)
        if cam is not None:
            try:
                d = np.asarray(cam.look_at, np.float64) - np.asarray(cam.position, np.float64)
                if np.linalg.norm(d) > 1e-6:
                    return d
            except AssertionError:  # the page has not reported its camera yet
                pass
        lay = self.s.layout
        return np.asarray(lay.camera_look_at, np.float64) - np.asarray(lay.camera_position)

    def draw_side_by_side(self) -> None:
        """Two copies of the view's cloud: GM top k (left), Ranker top k (right)."""
        b, c, r, vid = self.s.bundle, self.s.candidates, self.s.ranking, self.s.view_id
        with self.s.api.atomic():
            self._clear_copies()
            on = self.gui_side.value and c is not None and r.scores is not None
            self._hide_scene(bool(on))
            if not on or b is None or vid is None:
                return
            k = min(int(self.gui_k.value), len(c))
            gm, em = self._orders(k)
            hand = self.s.app.hand_name
            meshes = {"gm": posed_meshes(hand, c.waypoints[gm, -1])}
            if em is not None:
                meshes["em"] = posed_meshes(hand, c.waypoints[em, -1])
            cloud = np.asarray(b.cloud(vid), np.float32)
            pts = np.vstack([cloud, *[m.vertices[::5] for ms in meshes.values() for m in ms]])
            left, right, _ = side_by_side_offsets(pts, self._view_dir())
            top = np.array([*pts[:, :2].mean(axis=0), pts[:, 2].max() + 0.03])
            self._pair = (pts, left, right)
            for key, shift, idx, text in (
                ("gm", left, gm, f"{GM_LIKELIHOOD} top {k}"),
                ("em", right, em, f"{r.scorer} top {k}"),
            ):
                self.copy_nodes[key] = self.scene.add_frame(
                    f"/compare/{key}", position=tuple(shift), show_axes=False
                )
                if idx is None:
                    self.labels[key] = self.scene.add_label(
                        f"/compare/{key}/label",
                        f"{r.scorer} is not an EM: pick one in Ranker",
                        position=tuple(top),
                        anchor="bottom-center",
                    )
                    continue
                self.copy_nodes[f"{key}/cloud"] = self.scene.add_point_cloud(
                    f"/compare/{key}/cloud",
                    cloud,
                    np.tile(np.asarray(CLOUD_RGB, np.uint8), (len(cloud), 1)),
                    point_size=0.003,
                    point_shape="circle",
                )
                rgb = outcome_rgb([c.outcome[i] for i in idx])
                for i, mesh, col in zip(idx, meshes[key], rgb, strict=True):
                    h = self.scene.add_mesh_simple(
                        f"/compare/{key}/hands/{int(i)}",
                        mesh.vertices.astype(np.float32),
                        mesh.faces.astype(np.uint32),
                        color=tuple(int(x) for x in col),
                        opacity=0.5,
                        **NO_SHADOWS,
                    )
                    h.on_click(
                        lambda _e, j=int(i): self.s.guard("Select", self.s.select_candidate, j)
                    )
                    self.copy_hands[key].append(h)
                self.labels[key] = self.scene.add_label(
                    f"/compare/{key}/label", text, position=tuple(top), anchor="bottom-center"
                )
            self._highlight()

    def _highlight(self) -> None:
        sel = self.s.selected
        for hands in self.copy_hands.values():
            for h in hands:
                h.opacity = 0.95 if sel is not None and h.name.endswith(f"/{sel}") else 0.5

    def frame_pair(self) -> None:
        """Back the page's camera off along its own direction until both copies fit."""
        cam = getattr(self.s.api, "camera", None)
        pair = getattr(self, "_pair", None)
        if cam is None or pair is None or not self.copy_nodes:
            return
        pts, left, right = pair
        d = self._view_dir()
        d = d / np.linalg.norm(d)
        _, _, width = side_by_side_offsets(pts, d)
        up = np.cross(np.cross(d, (0.0, 0.0, 1.0)), d)
        up = up / max(float(np.linalg.norm(up)), 1e-9)
        along = pts @ up
        height = float(along.max() - along.min()) + 0.06
        try:
            fov, aspect, px = float(cam.fov), float(cam.aspect), float(cam.image_width)
        except (AssertionError, ZeroDivisionError):
            fov, aspect, px = np.deg2rad(50.0), 1.0, 0.0
        # the control panel covers the canvas's right: fit the pair into the part left of it
        free = min(max(1.0 - (PANEL_WIDTH + 24) / px, 0.4), 1.0) if px > 0 else 1.0
        centre = (pts.min(axis=0) + pts.max(axis=0)) / 2 + (left + right) / 2
        dist = framing_distance(width, height, fov, aspect * free)
        right_dir = np.cross(d, (0.0, 0.0, 1.0))
        right_dir /= max(float(np.linalg.norm(right_dir)), 1e-9)
        half_x = dist * np.tan(fov / 2) * aspect  # the canvas's half width at the pair
        look = centre + (1.0 - free) * half_x * right_dir
        with self.s.api.atomic():  # position first: viser moves look_at along with it
            cam.position = tuple(look - d * dist)
            cam.look_at = tuple(look)

    def _frame_after_open(self) -> None:
        """Frame both copies once ``Session.open_scene`` has framed the object: it does so
        after the panels' ``on_scene`` in the same locked block, so a thread that takes the
        session lock runs after it."""

        def run() -> None:
            with self.s.lock:
                self.s.guard("Frame", self.frame_pair)

        threading.Thread(target=run, daemon=True).start()

    # -- filtered set ------------------------------------------------------------------------

    def _set_spec(self, ds, sample, name: str):
        """A scorer's scores of the set: an array from the index, a SceneScorer, or None."""
        if name == GM_LIKELIHOOD:
            return sample.columns["likelihood"]
        col = stored_column(name)
        if col is not None:
            return sample.columns[col]
        sc = self.s.app.scorer(name)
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

        cache = set_cache(self.s.app)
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
        known = set_cache(self.s.app).known(sample)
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
