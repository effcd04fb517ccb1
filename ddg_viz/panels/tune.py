"""Tune: GA1–3 / SA1–3 from ``ddg.opt`` on an EM checkpoint (paper defaults editable), the
iterates animated on a hand, the EM score per iteration, and the simulated outcome of the
tuned grasp next to the original's."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from ddg.em import to_camera_frame, to_world_frame
from ddg.errors import DdgError
from ddg.opt import (
    GA_METHODS,
    METHODS,
    GAConfig,
    SAConfig,
    TableCollision,
    TuneResult,
    gradient_ascent,
    simulated_annealing,
    tune_top,
)
from ddg_viz._hands import HandRig, hand
from ddg_viz.panels._base import Panel

LABELS = tuple(m.upper() for m in METHODS)
_SERIES = ({"label": "iteration"}, {"label": "EM score", "stroke": "#d62728", "width": 2})


def _fields(config_cls) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(config_cls) if f.name != "method"]


class TunePanel(Panel):
    key, title, tab = "tune", "Tune", "Tune"

    def build(self) -> None:
        init = self.s.layout.tune_method.upper()
        self.gui_method = self.gui.add_dropdown(
            "Method", LABELS, initial_value=init if init in LABELS else LABELS[0]
        )
        self.gui_ga = self._params("GA parameters (paper defaults)", GAConfig)
        self.gui_sa = self._params("SA parameters (paper defaults)", SAConfig)
        self.gui_seed = self.gui.add_number("SA seed", 0, step=1)
        self.gui_run = self.gui.add_button("Run")
        self.gui_progress = self.gui.add_progress_bar(0.0, visible=False, animated=True)
        self.gui_plot = self.gui.add_uplot(
            (np.zeros(1), np.full(1, np.nan)),
            _SERIES,
            title="EM score per iteration",
            scales={"x": {"time": False}},
            aspect=1.6,
        )
        self.gui_iter = self.gui.add_slider("Iterate", 0, 1, 1, 0, disabled=True)
        self.gui_sim = self.gui.add_button("Simulate tuned grasp", disabled=True)
        self.gui_result = self.gui.add_markdown("")
        self.result: TuneResult | None = None
        self.path_world: np.ndarray | None = None
        self.start: int | None = None
        self.view_id: int | None = None
        self.outcomes: dict | None = None
        self.rig: HandRig | None = None
        self.worker: threading.Thread | None = None

        self.gui_run.on_click(lambda _e: self._bg(self.run))
        self.gui_sim.on_click(lambda _e: self._bg(self.simulate))

        @self.gui_iter.on_update
        def _(_e) -> None:
            if not self._quiet and self.path_world is not None:
                self.show_iterate(int(self.gui_iter.value))

    def _params(self, title: str, config_cls) -> dict:
        handles = {}
        with self.gui.add_folder(title, expand_by_default=False):
            for f in _fields(config_cls):
                handles[f.name] = self.gui.add_number(
                    f.name,
                    f.default,
                    step=1 if isinstance(f.default, int) else None,
                    hint=f"the paper's value: {f.default}",
                )
        return handles

    def _bg(self, fn) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify("Tune", "already running for this page")
            return
        self.worker = threading.Thread(target=lambda: self.s.guard("Tune", fn), daemon=True)
        self.worker.start()

    @property
    def method(self) -> str:
        """The selected method as ``ddg.opt`` spells it ("ga1" … "sa3")."""
        return str(self.gui_method.value).lower()

    def configs(self) -> tuple[GAConfig, SAConfig]:
        """The panel's GA and SA parameters (ConfigError for an out-of-range value)."""

        def read(config_cls, handles, method):
            vals = {f.name: type(f.default)(handles[f.name].value) for f in _fields(config_cls)}
            return config_cls(method=method, **vals)

        ga = read(GAConfig, self.gui_ga, self.method if self.method in GA_METHODS else "ga3")
        sa = read(SAConfig, self.gui_sa, "sa3" if self.method in GA_METHODS else self.method)
        return ga, sa

    def on_scene(self) -> None:
        self.result, self.path_world, self.outcomes, self.start = None, None, None, None
        self.gui_result.content = ""
        self.gui_sim.disabled = True
        if self.rig is not None:
            self.rig.set_visible(False)

    def _scorer(self):
        s = self.s
        if s.candidates is None:
            raise DdgError("open a scene first")
        scorer = s.app.scorer(s.ranking.scorer)
        if scorer.tunable:
            return scorer
        loaded = [n for n in s.app.scorer_names() if s.app.scorer(n).tunable]
        if loaded:
            raise DdgError(
                f"tuning needs an EM checkpoint as objective, and the ranker is "
                f"{scorer.name!r}: pick one of {', '.join(loaded)} in the Rank panel"
            )
        raise DdgError(
            f"tuning needs an EM checkpoint as objective, and none is loaded (ranker "
            f"{scorer.name!r}); start ddg-viz with --em DIR holding a .safetensors checkpoint"
        )

    def run(self, animate_s: float = 1.5) -> TuneResult:
        """Tune the selected candidate, or (none selected) the EM's top one on its view via
        ``ddg.opt.tune_top``, as the paper does; iterates are in that view's camera frame."""
        s = self.s
        scorer = self._scorer()
        ga, sa = self.configs()
        c, b, h = s.candidates, s.bundle, hand(s.app.hand_name)
        i = int(s.top(1)[0]) if s.selected is None else s.selected
        v = int(c.view_id[i])
        T = b.view(v).T_world_cam
        feats = scorer.features(b, v)
        rng = int(self.gui_seed.value)
        self.gui_progress.visible = True
        self.gui_progress.value = 50.0
        try:
            if s.selected is None:
                sel = np.flatnonzero(c.view_id == v)
                w_cam = to_camera_frame(c.waypoints[sel], T)
                res = tune_top(
                    self.method,
                    scorer.ranker,
                    feats,
                    w_cam,
                    c.grasp_type[sel],
                    h,
                    T,
                    ga=ga,
                    sa=sa,
                    rng=rng,
                )
                dist = np.abs(w_cam - res.path[0]).reshape(len(sel), -1).max(axis=1)
                i = int(sel[np.argmin(dist)])  # the start tune_top chose
            else:
                w_cam = to_camera_frame(c.waypoints[i], T)
                objective = scorer.ranker.objective(feats)
                n_types = scorer.ranker.config.n_types
                if self.method in GA_METHODS:
                    res = gradient_ascent(objective, w_cam, int(c.grasp_type[i]), h, ga, n_types)
                else:
                    res = simulated_annealing(
                        objective,
                        w_cam,
                        int(c.grasp_type[i]),
                        h,
                        TableCollision(h, T),
                        sa,
                        rng,
                        n_types,
                    )
        finally:
            self.gui_progress.visible = False
        self.result, self.start, self.view_id, self.outcomes = res, i, v, None
        self.path_world = to_world_frame(res.path, T)
        self.gui_plot.data = (np.arange(len(res.scores), dtype=np.float64), res.scores)
        with self.quiet():
            self.gui_iter.max = max(res.n_iterations, 1)
        self.gui_iter.disabled = False
        self.gui_sim.disabled = False
        extra = ""
        if res.method not in GA_METHODS:
            extra = f", {res.rejected_collisions} moves rejected (table)"
            extra += ", stopped early" if res.stopped_early else ""
        self.gui_result.content = (
            f"{res.method.upper()} from candidate {i} (view {v}): EM {res.start_score:.4f} → "
            f"{res.score:.4f} in {res.n_iterations} iterations{extra}"
        )
        pause = animate_s / max(len(self.path_world), 1)
        for k in range(len(self.path_world)):  # the iterates, animated on the hand
            self.show_iterate(k)
            time.sleep(pause)
        s.events.append(f"tune {res.method.upper()}")
        return res

    def show_iterate(self, k: int) -> None:
        if self.rig is None:
            self.rig = HandRig(self.scene, "/tune/hand", self.s.app.hand_name, color=(230, 120, 60))
        self.rig.set_visible(True)
        self.rig.pose(self.path_world[k][-1])
        with self.quiet():
            self.gui_iter.value = k

    def simulate(self) -> dict:
        """Simulate the original and the tuned grasp: predicted vs actual, side by side."""
        from ddg.sim import simulate

        if self.result is None:
            raise DdgError("run a tuning first")
        b, c, i = self.s.bundle, self.s.candidates, self.start
        orig = c.outcome[i]
        if orig is None:
            orig = simulate(b.scene, c.waypoints[i]).outcome
        tuned_world = to_world_frame(self.result.waypoints, b.view(self.view_id).T_world_cam)
        tuned = simulate(b.scene, tuned_world).outcome
        s0, s1 = self.result.start_score, self.result.score
        self.outcomes = {"original": orig, "tuned": tuned, "em": (s0, s1)}
        warn = ""
        if s1 > s0 and orig == "success" and tuned != "success":
            warn = " — **predicted up, actual down**"
        self.gui_result.content = (
            "| | EM predicted | simulated |\n|---|---|---|\n"
            f"| original | {s0:.4f} | {orig} |\n| tuned | {s1:.4f} | {tuned} |\n{warn}"
        )
        self.s.events.append("simulate tuned")
        return self.outcomes
