"""Compare: the GM's order against an EM's, on the open scene and on the Browse filtered set.

The panel holds the ranker, the ranks table and the side-by-side copies in 3D; its curves, ROC
and confusion matrix are :mod:`ddg_viz.panels.compare_curves`.

- *Ranker* is the session's ranking (``Session.rerank``), shared with the other workspaces.
- *Side by side in 3D*: two copies of the scene, each the view's partial cloud with one order's
  top k hands coloured by stored outcome and a 3D label, moved apart along the camera's right
  (:func:`ddg.eval.side_by_side_offsets`), the camera backed off to show both. While it is on,
  the Scene workspace's own hands and cloud are hidden; unticking restores them. viser tells
  the server nothing about which tab a page shows, so the box starts ticked when the layout
  opens on Compare and ticks itself when a Compare control is used.
- The ranks table is HTML with coloured outcome cells, sized for the 500 px panel. Under the
  GM likelihood there is no EM order, and the table says so instead of repeating the GM's.
"""

from __future__ import annotations

import threading

import numpy as np

from ddg.eval import framing_distance, order, side_by_side_offsets
from ddg_viz._colors import OUTCOME_RGB, outcome_rgb
from ddg_viz._defaults import PANEL_WIDTH
from ddg_viz._hands import posed_meshes
from ddg_viz._render import NO_SHADOWS
from ddg_viz._scorers import GM_LIKELIHOOD
from ddg_viz.panels._base import Panel
from ddg_viz.panels.compare_curves import CompareCurves

MAX_K = 20
"""Most hands per ranker in 3D."""
CLOUD_RGB = (125, 135, 155)
"""The copies' clouds are one neutral colour, so the hands' outcome colours stand out."""
HELP = (
    "The GM likelihood's order against the <b>Ranker</b>'s. <i>Side by side in 3D</i> shows "
    "both top k in 3D, hands coloured by stored outcome "
    "(<b style='color:rgb{s}'>success</b>, <b style='color:rgb{f}'>failure</b>, "
    "<b style='color:rgb{c}'>collided</b>), and hides the <i>Scene</i> workspace's own hands "
    "and cloud until unticked."
).format(s=OUTCOME_RGB["success"], f=OUTCOME_RGB["failure"], c=OUTCOME_RGB["collided"])


class ComparePanel(CompareCurves, Panel):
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
        self._build_curves()
        self.copy_hands: dict[str, list] = {"gm": [], "em": []}
        self.copy_nodes: dict[str, object] = {}
        self.labels: dict[str, object] = {}
        self._hidden = False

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
