"""Generative model: the top-k candidate hands under the current ranking (meshes, or line
skeletons that stay readable at 10–100), coloured with a colour bar, a score threshold, the
selected candidate's facts (its proposing and EM-paired views), the query densities per grasp
type and link, and a live "Propose" on the shown view with GM1 or GM2.

Glyphs: "auto" draws meshes up to :data:`MESH_MAX` hands and skeletons beyond; the selected
candidate is always a mesh, opaque, so it stands out of the others.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ddg.errors import DdgError
from ddg.gm import GRASP_TYPES
from ddg.hands import skeleton_segments
from ddg_viz._colors import colour_bar_html, outcome_legend_html, outcome_rgb, ramp
from ddg_viz._hands import hand, posed_meshes
from ddg_viz._inputs import checked_number
from ddg_viz._layout import CANDIDATE_COLOURS
from ddg_viz._render import NO_SHADOWS
from ddg_viz._scene_data import Candidates
from ddg_viz.panels._base import Panel

GM_CHOICES = {"GM1": ("gm1", 10), "GM2": ("gm2", 50)}
"""Propose's generative models: label → (shipped GM, grasps kept per type, the paper's)."""
ALL_LINKS = "(all links)"
PICK = "(pick a candidate)"
GLYPHS = ("auto", "hand mesh", "skeleton")
MESH_MAX = 5
"""Hands drawn as meshes under the "auto" glyph; more become skeletons."""
K_MAX = 100


class GMPanel(Panel):
    key, title, tab = "gm", "Generative model", "Scene"
    section = "Candidates and query densities"

    def build(self) -> None:
        lay = self.s.layout
        self.gui_show = self.gui.add_checkbox("Candidate hands", lay.layers["candidates"])
        self.gui_k = self.gui.add_slider("Top k", 1, K_MAX, 1, lay.top_k)
        self.gui_glyph = self.gui.add_dropdown(
            "Glyph",
            GLYPHS,
            initial_value="auto",
            hint=f"auto: meshes up to {MESH_MAX} hands, line skeletons beyond",
        )
        self.gui_colour = self.gui.add_dropdown(
            "Colour by", CANDIDATE_COLOURS, initial_value=lay.candidate_colour
        )
        self.gui_legend = self.gui.add_html("")
        self.gui_threshold = self.gui.add_slider(
            "Hide below",
            0.0,
            1.0,
            0.01,
            0.0,
            hint="hide candidates whose ranking score is below this fraction of the way from "
            "the lowest to the highest score (EM scores: the probability itself)",
        )
        self.gui_pick = self.gui.add_dropdown("Candidate", (PICK,))
        self.gui_facts = self.gui.add_markdown("*Click a hand in 3D or pick a candidate.*")
        self.gui_paired = self.gui.add_button("Show with its paired view", disabled=True)
        self.gui_densities = self.gui.add_checkbox("Query densities", lay.layers["densities"])
        self.gui_type = self.gui.add_dropdown("Grasp type", GRASP_TYPES)
        self.gui_link = self.gui.add_dropdown("Link", (ALL_LINKS,))
        self.gui_gm = self.gui.add_dropdown(
            "Generative model",
            tuple(GM_CHOICES),
            initial_value="GM1",
            hint="GM1: one model per demonstration, 10 grasps per type; GM2: view-based models "
            "with clustered contacts, 50 per type (learned on first use, about 30 s)",
        )
        self.gui_propose = self.gui.add_button("Propose on this view")
        self.gui_progress = self.gui.add_markdown("")
        self.hands: list = []
        self.shown: np.ndarray = np.zeros(0, np.int64)
        self.density_nodes: list = []
        self.worker: threading.Thread | None = None
        self._visible = True
        self.replaying = False
        """A trial of the selected candidate is shown in Replay: its static hand turns into a
        faint ghost so that the replayed hand and its contacts stay visible."""

        for h in (self.gui_show, self.gui_colour, self.gui_glyph, self.gui_threshold):
            h.on_update(lambda _e: self._quiet or self.s.guard("Candidates", self.on_rank))

        @self.gui_k.on_update
        def _(_e) -> None:
            if self._quiet:
                return
            k = self.s.guard("Top k", checked_number, self.gui_k.value, "Top k", 1, K_MAX, True)
            if k is not None:
                self.s.layout.top_k = int(k)
                self.s.guard("Top k", self.on_rank)

        @self.gui_pick.on_update
        def _(_e) -> None:
            head = self.gui_pick.value.split(" ")[0].lstrip("#")
            if not self._quiet and head.isdigit():
                self.s.guard("Select", self.s.select_candidate, int(head))

        self.gui_paired.on_click(lambda _e: self.s.guard("Paired view", self.show_paired_view))
        for h in (self.gui_densities, self.gui_type, self.gui_link):
            h.on_update(lambda _e: self._quiet or self.s.guard("Densities", self.draw_densities))
        self.gui_propose.on_click(lambda _e: self.propose_async())

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self.gui_facts.content = "*Click a hand in 3D or pick a candidate.*"
        self.gui_paired.disabled = True
        self.on_rank()
        self.draw_densities()

    def visible_top(self) -> np.ndarray:
        """The top-k candidates under the ranking whose score passes the threshold."""
        top = self.s.top(int(self.gui_k.value))
        scores = self.s.ranking.scores
        t = float(self.gui_threshold.value)
        if scores is None or t <= 0 or not len(top):
            return top
        v = np.asarray(scores, np.float64)
        if self.s.app.is_em(self.s.ranking.scorer):
            keep = v[top] >= t
        else:
            lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
            keep = v[top] >= lo + t * (hi - lo)
        return top[keep]

    def on_rank(self) -> None:
        c = self.s.candidates
        if c is None:
            return
        top = self.visible_top()
        labels = [self._label(i) for i in top]
        sel = self.s.selected
        if sel is not None and sel not in top:
            labels.append(self._label(sel) + " (selected)")
        with self.quiet():
            self.gui_pick.options = [PICK, *labels]
            self.gui_pick.value = next(
                (o for o in labels if sel is not None and o.split(" ")[0] == f"#{sel}"), PICK
            )
        self.draw_candidates()

    def _label(self, i: int) -> str:
        c, r = self.s.candidates, self.s.ranking
        rank = int(r.em_rank[i]) if r.em_rank is not None else int(c.gm_rank[i])
        return f"#{int(i)} · rank {rank} · {c.type_name(i)} · {c.outcome[i] or 'unsimulated'}"

    def on_select(self) -> None:
        i = self.s.selected
        f = self.s.candidate_facts(i)
        c = self.s.candidates
        paired = int(c.view_id[i])
        em = "—" if f["em_score"] is None else f"{f['em_score']:.3f} (rank {f['em_rank']})"
        gid = f"grasp {f['grasp_id']}" if f["grasp_id"] >= 0 else "a live proposal"
        self.gui_facts.content = (
            f"**#{i}** ({gid}) {f['type']} · likelihood {f['likelihood']:.3g} · GM rank "
            f"{f['gm_rank']} · EM {em}  \n"
            f"outcome **{f['outcome'] or 'unsimulated'}**"
            + (f" ({f['cause']})" if f["cause"] else "")
            + f" · proposed from view {c.proposed_from(i)}, EM-paired with view {paired}"
        )
        self.gui_paired.disabled = paired == self.s.view_id
        self.gui_paired.label = f"Show with its paired view ({paired})"
        self.on_rank()

    def show_paired_view(self) -> None:
        i = self.s.selected
        if i is None:
            raise DdgError("select a candidate first")
        self.s.select_view(int(self.s.candidates.view_id[i]))
        self.gui_paired.disabled = True

    # -- layers ------------------------------------------------------------------------------

    def colour_values(self) -> tuple[np.ndarray | None, str]:
        """The scalar the hands are coloured by (None: outcome colours) and its name."""
        c, r = self.s.candidates, self.s.ranking
        mode = self.gui_colour.value
        if mode == "outcome":
            return None, "outcome"
        if mode == "em" and self.s.app.is_em(r.scorer):
            return np.asarray(r.scores, np.float64), f"{r.scorer} score (success probability)"
        return np.asarray(c.likelihood, np.float64), "GM likelihood"

    def colours(self, idx: np.ndarray) -> np.ndarray:
        v, _ = self.colour_values()
        if v is None:
            return outcome_rgb([self.s.candidates.outcome[i] for i in idx])
        lo, hi = self._range(v[idx])
        return ramp(v[idx], lo, hi)

    @staticmethod
    def _range(v: np.ndarray) -> tuple[float, float]:
        ok = np.isfinite(v)
        return (float(v[ok].min()), float(v[ok].max())) if ok.any() else (0.0, 1.0)

    def set_replaying(self, replaying: bool) -> None:
        if replaying != self.replaying:
            self.replaying = replaying
            self.draw_candidates()

    def set_visible(self, visible: bool) -> None:
        """Show or hide the candidate hands (the Compare workspace draws its own)."""
        self._visible = visible
        for h in self.hands:
            h.visible = visible and bool(self.gui_show.value)

    def draw_candidates(self) -> None:
        c = self.s.candidates
        with self.s.api.atomic():
            for h in self.hands:
                h.remove()
            self.hands = []
            self.shown = np.zeros(0, np.int64)
            top = self.visible_top()
            v, name = self.colour_values()
            if v is None:
                self.gui_legend.content = outcome_legend_html()
            else:
                lo, hi = self._range(v[top] if len(top) else v)
                self.gui_legend.content = colour_bar_html(f"colour: {name}, shown hands", lo, hi)
            if c is None or not self.gui_show.value:
                return
            idx = top
            sel = self.s.selected
            if sel is not None and sel not in idx:
                idx = np.append(idx, sel)
            self.shown = idx
            rgb = self.colours(idx)
            if self.replaying:  # the others step back behind the replayed trial
                rgb = (0.3 * rgb + 0.7 * 215).astype(np.uint8)
            glyph = self.gui_glyph.value
            as_mesh = glyph == "hand mesh" or (glyph == "auto" and len(idx) <= MESH_MAX)
            mesh_idx = idx if as_mesh else idx[idx == sel]
            meshes = posed_meshes(self.s.app.hand_name, c.waypoints[mesh_idx, -1])
            for i, mesh in zip(mesh_idx, meshes, strict=True):
                is_sel = int(i) == sel
                col = rgb[list(idx).index(i)]
                h = self.scene.add_mesh_simple(
                    f"/gm/candidates/{int(i)}",
                    mesh.vertices.astype(np.float32),
                    mesh.faces.astype(np.uint32),
                    color=tuple(int(x) for x in col),
                    opacity=(0.12 if self.replaying else 1.0) if is_sel else 0.3,
                    **NO_SHADOWS,
                    visible=self._visible,
                )
                h.on_click(lambda _e, k=int(i): self.s.guard("Select", self.s.select_candidate, k))
                self.hands.append(h)
            if not as_mesh:
                rest = idx[idx != sel]
                if len(rest):
                    seg = skeleton_segments(hand(self.s.app.hand_name), c.waypoints[rest, -1])
                    cols = np.repeat(rgb[idx != sel][:, None], seg.shape[1], axis=1)
                    h = self.scene.add_line_segments(
                        "/gm/skeletons",
                        seg.reshape(-1, 2, 3).astype(np.float32),
                        np.repeat(cols.reshape(-1, 1, 3), 2, axis=1),
                        thickness=2.5,
                        thickness_units="screen",
                        visible=self._visible,
                    )
                    self.hands.append(h)

    def draw_densities(self) -> None:
        for h in self.density_nodes:
            h.remove()
        self.density_nodes = []
        c = self.s.candidates
        props = None if c is None else c.proposals
        if props is None or not self.gui_densities.value:
            return
        samples = props.query_samples(GRASP_TYPES.index(self.gui_type.value))
        with self.quiet():
            self.gui_link.options = (ALL_LINKS, *samples)
        links = samples if self.gui_link.value == ALL_LINKS else [self.gui_link.value]
        for link in links:
            pos, w = samples[link]
            if not len(w):
                continue
            rel = w / max(float(w.max()), 1e-12)
            for b, (lo, hi) in enumerate(((0, 0.33), (0.33, 0.66), (0.66, 1.01))):
                m = (rel >= lo) & (rel < hi)  # weight shown by size: three size classes
                if m.any():
                    self.density_nodes.append(
                        self.scene.add_point_cloud(
                            f"/gm/density/{link}/{b}",
                            pos[m].astype(np.float32),
                            ramp(rel[m], 0.0, 1.0),
                            point_size=0.002 + 0.002 * b,
                            point_shape="circle",
                        )
                    )

    # -- live GM1 / GM2 ----------------------------------------------------------------------

    def propose(self) -> Candidates:
        """Run the chosen GM on the shown view's cloud and make its proposals the candidates;
        the replay and tuning of the previous candidates are cleared (they no longer apply)."""
        s = self.s
        b, vid = s.bundle, s.view_id
        if b is None or vid is None:
            raise DdgError("open a scene first")
        label = self.gui_gm.value
        name, per_type = GM_CHOICES[label]
        gm = s.app.gm(name)
        props = gm.propose(b.cloud(vid), b.view(vid).T_world_cam[:3, 3], rng=0, per_type=per_type)
        m = len(props)
        cands = Candidates(
            waypoints=np.asarray(props.waypoints),
            grasp_type=np.asarray(props.grasp_type),
            likelihood=np.asarray(props.likelihood),
            gm_rank=np.asarray(props.rank),
            outcome=[None] * m,
            cause=[None] * m,
            grasp_id=np.full(m, -1),
            view_id=np.full(m, vid),
            stored_em={},
            source=f"{label} live",
            proposals=props,
            proposing_view=int(vid),
        )
        for key in ("replay", "tune", "compare"):
            p = s.panels.get(key)
            if p is not None:
                p.on_scene()
        s.set_candidates(cands)
        self.draw_densities()
        s.notify("Propose", f"{label} proposed {m} grasps on view {vid}")
        return cands

    def propose_async(self) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify("Propose", "a GM is already running for this page")
            return

        label = self.gui_gm.value

        def run() -> None:
            t0 = time.perf_counter()
            done = threading.Event()
            self.gui_propose.disabled = True

            def tick() -> None:
                while not done.wait(0.5):
                    self.gui_progress.content = (
                        f"{label} searching… {time.perf_counter() - t0:.0f} s "
                        "(about 10–30 s on 2 cores)"
                    )

            threading.Thread(target=tick, daemon=True).start()
            try:
                cands = self.s.guard("Propose", self.propose)
                took = time.perf_counter() - t0
                self.gui_progress.content = (
                    f"{label} proposed {len(cands)} grasps in {took:.1f} s" if cands else ""
                )
            finally:
                done.set()
                self.gui_propose.disabled = False

        self.worker = threading.Thread(target=run, daemon=True)
        self.worker.start()
