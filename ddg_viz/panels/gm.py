"""Generative model: candidate hands (top-k, translucent, coloured), their facts, query
densities per grasp type and link, and a live GM1 "Propose" on the current view."""

from __future__ import annotations

import threading

import numpy as np

from ddg.gm import GRASP_TYPES
from ddg_viz._colors import outcome_rgb, ramp
from ddg_viz._hands import posed_meshes
from ddg_viz._layout import CANDIDATE_COLOURS
from ddg_viz._scene_data import Candidates
from ddg_viz.panels._base import Panel

ALL_LINKS = "(all links)"


class GMPanel(Panel):
    key, title, tab = "gm", "Generative model", "Scene"
    section = "Candidates and query densities"

    def build(self) -> None:
        lay = self.s.layout
        self.gui_show = self.gui.add_checkbox("Candidate hands", lay.layers["candidates"])
        self.gui_k = self.gui.add_slider("Top k", 1, 50, 1, lay.top_k)
        self.gui_colour = self.gui.add_dropdown(
            "Colour by", CANDIDATE_COLOURS, initial_value=lay.candidate_colour
        )
        self.gui_pick = self.gui.add_dropdown("Candidate", ("(none)",))
        self.gui_facts = self.gui.add_markdown("")
        self.gui_densities = self.gui.add_checkbox("Query densities", lay.layers["densities"])
        self.gui_type = self.gui.add_dropdown("Grasp type", GRASP_TYPES)
        self.gui_link = self.gui.add_dropdown("Link", (ALL_LINKS,))
        self.gui_propose = self.gui.add_button("Propose (GM1 on this view)")
        self.gui_progress = self.gui.add_progress_bar(0.0, visible=False, animated=True)
        self.hands: list = []
        self.density_nodes: list = []
        self.worker: threading.Thread | None = None

        for h in (self.gui_show, self.gui_colour):
            h.on_update(lambda _e: self._quiet or self.s.guard("Candidates", self.draw_candidates))

        @self.gui_k.on_update
        def _(_e) -> None:
            self.s.layout.top_k = int(self.gui_k.value)
            if not self._quiet:
                self.s.guard("Top k", self.on_rank)

        @self.gui_pick.on_update
        def _(_e) -> None:
            if not self._quiet and self.gui_pick.value[:1].isdigit():
                self.s.guard(
                    "Select", self.s.select_candidate, int(self.gui_pick.value.split(" ")[0])
                )

        for h in (self.gui_densities, self.gui_type, self.gui_link):
            h.on_update(lambda _e: self._quiet or self.s.guard("Densities", self.draw_densities))
        self.gui_propose.on_click(lambda _e: self.propose_async())

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self.on_rank()
        self.draw_densities()

    def on_rank(self) -> None:
        top = self.s.top(int(self.gui_k.value))
        c = self.s.candidates
        labels = [f"{i} · {c.type_name(i)} · {c.outcome[i] or 'unsimulated'}" for i in top]
        with self.quiet():
            self.gui_pick.options = labels or ["(none)"]
            if self.s.selected is not None and self.s.selected in top:
                self.gui_pick.value = labels[list(top).index(self.s.selected)]
        self.draw_candidates()

    def on_select(self) -> None:
        i = self.s.selected
        f = self.s.candidate_facts(i)
        em = "—" if f["em_score"] is None else f"{f['em_score']:.3f} (rank {f['em_rank']})"
        self.gui_facts.content = (
            f"**#{i}** {f['type']} · likelihood {f['likelihood']:.2f} · GM rank {f['gm_rank']}  \n"
            f"EM {em} · outcome **{f['outcome'] or 'unsimulated'}**"
            + (f" ({f['cause']})" if f["cause"] else "")
        )
        with self.quiet():
            for o in self.gui_pick.options:
                if o.split(" ")[0] == str(i):
                    self.gui_pick.value = o
        self.draw_candidates()

    # -- layers ------------------------------------------------------------------------------

    def colours(self, idx: np.ndarray) -> np.ndarray:
        c, r = self.s.candidates, self.s.ranking
        mode = self.gui_colour.value
        if mode == "outcome":
            return outcome_rgb([c.outcome[i] for i in idx])
        v = r.scores if mode == "em" and self.s.app.is_em(r.scorer) else c.likelihood
        return ramp(np.asarray(v, np.float64))[idx]

    def draw_candidates(self) -> None:
        c = self.s.candidates
        with self.s.api.atomic():
            for h in self.hands:
                h.remove()
            self.hands = []
            if c is None or not self.gui_show.value:
                return
            idx = self.s.top(int(self.gui_k.value))
            if self.s.selected is not None and self.s.selected not in idx:
                idx = np.append(idx, self.s.selected)
            meshes = posed_meshes(self.s.app.hand_name, c.waypoints[idx, -1])
            for i, mesh, rgb in zip(idx, meshes, self.colours(idx), strict=True):
                sel = int(i) == self.s.selected
                h = self.scene.add_mesh_simple(
                    f"/gm/candidates/{int(i)}",
                    mesh.vertices.astype(np.float32),
                    mesh.faces.astype(np.uint32),
                    color=tuple(int(x) for x in rgb),
                    opacity=0.9 if sel else 0.3,
                    cast_shadow=False,
                    receive_shadow=False,
                )
                h.on_click(lambda _e, k=int(i): self.s.guard("Select", self.s.select_candidate, k))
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

    # -- live GM1 ----------------------------------------------------------------------------

    def propose(self) -> Candidates:
        """Run GM1 on the current view's cloud and make its proposals the candidates."""
        s = self.s
        b, vid = s.bundle, s.view_id
        if b is None or vid is None:
            from ddg.errors import DdgError

            raise DdgError("open a scene first")
        gm = s.app.gm1()
        props = gm.propose(b.cloud(vid), b.view(vid).T_world_cam[:3, 3], rng=0, per_type=10)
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
            source="GM1 live",
            proposals=props,
        )
        s.set_candidates(cands)
        self.draw_densities()
        s.notify("Propose", f"GM1 proposed {m} grasps on view {vid}")
        return cands

    def propose_async(self) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify("Propose", "GM1 is already running for this page")
            return

        def run() -> None:
            self.gui_progress.visible = True
            self.gui_progress.value = 50.0
            try:
                self.s.guard("Propose", self.propose)
            finally:
                self.gui_progress.visible = False

        self.worker = threading.Thread(target=run, daemon=True)
        self.worker.start()
