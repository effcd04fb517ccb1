"""Tune: GA1–3 / SA1–3 on the EM (paper defaults editable), iterates animated on a hand, EM
score per iteration, and the simulated outcome of the tuned grasp next to the original's."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np

from ddg.errors import DdgError
from ddg_viz import _tune
from ddg_viz._hands import HandRig, hand
from ddg_viz.panels._base import Panel

_SERIES = ({"label": "iteration"}, {"label": "EM score", "stroke": "#d62728", "width": 2})


class TunePanel(Panel):
    key, title = "tune", "Tune"

    def build(self) -> None:
        self.gui_method = self.gui.add_dropdown(
            "Method", _tune.METHODS, initial_value=self.s.layout.tune_method
        )
        self.gui_params = {}
        with self.gui.add_folder("Parameters (paper defaults)", expand_by_default=False):
            for f in dataclasses.fields(_tune.TuneParams):
                v = f.default
                self.gui_params[f.name] = self.gui.add_number(
                    f.name, v, step=1 if isinstance(v, int) else None
                )
        self.gui_run = self.gui.add_button("Run")
        self.gui_progress = self.gui.add_progress_bar(0.0, visible=False)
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
        self.iterates: list = []
        self.start: int | None = None
        self.outcomes: dict | None = None
        self.rig: HandRig | None = None
        self.worker: threading.Thread | None = None

        self.gui_run.on_click(lambda _e: self._bg(self.run))
        self.gui_sim.on_click(lambda _e: self._bg(self.simulate))

        @self.gui_iter.on_update
        def _(_e) -> None:
            if not self._quiet and self.iterates:
                self.show_iterate(int(self.gui_iter.value))

    def _bg(self, fn) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify("Tune", "already running for this page")
            return
        self.worker = threading.Thread(target=lambda: self.s.guard("Tune", fn), daemon=True)
        self.worker.start()

    def params(self) -> _tune.TuneParams:
        vals = {}
        for f in dataclasses.fields(_tune.TuneParams):
            v = self.gui_params[f.name].value
            vals[f.name] = int(v) if isinstance(f.default, int) else float(v)
        return _tune.TuneParams(**vals)

    def on_scene(self) -> None:
        self.iterates, self.outcomes, self.start = [], None, None
        self.gui_result.content = ""
        self.gui_sim.disabled = True
        if self.rig is not None:
            self.rig.set_visible(False)

    def run(self, animate_s: float = 1.5) -> list:
        """Tune the EM's top grasp (the paper's start) with the chosen method."""
        s = self.s
        if s.candidates is None:
            raise DdgError("open a scene first")
        scorer = s.app.scorer(s.ranking.scorer)
        if not scorer.is_em:
            raise DdgError("tuning needs an EM: pick one in the Rank panel (load one with --em)")
        i = int(s.top(1)[0]) if s.selected is None else s.selected
        c, b = s.candidates, s.bundle

        def objective(W: np.ndarray) -> np.ndarray:
            n = len(W)
            cands = dataclasses.replace(
                c,
                waypoints=W,
                grasp_type=np.full(n, c.grasp_type[i]),
                likelihood=np.full(n, c.likelihood[i]),
                gm_rank=np.zeros(n, np.int64),
                outcome=[None] * n,
                cause=[None] * n,
                grasp_id=np.full(n, -1),
                view_id=np.full(n, c.view_id[i]),
                stored_em={},
                proposals=None,
            )
            return np.asarray(scorer.score(b, cands), np.float64)

        self.gui_progress.visible = True
        self.gui_progress.value = 10.0
        try:
            self.iterates = self._tune(self.gui_method.value, c.waypoints[i], objective)
        finally:
            self.gui_progress.visible = False
        self.start = i
        self.outcomes = None
        scores = np.array([sc for _, sc in self.iterates])
        self.gui_plot.data = (np.arange(len(scores), dtype=np.float64), scores)
        with self.quiet():
            self.gui_iter.max = max(len(self.iterates) - 1, 1)
        self.gui_iter.disabled = False
        self.gui_sim.disabled = False
        self.gui_result.content = (
            f"{self.gui_method.value} from candidate {i}: EM {scores[0]:.3f} → {scores[-1]:.3f} "
            f"in {len(scores) - 1} iterations"
        )
        pause = animate_s / max(len(self.iterates), 1)
        for k in range(len(self.iterates)):  # the iterates, animated on the hand
            self.show_iterate(k)
            time.sleep(pause)
        s.events.append(f"tune {self.gui_method.value}")
        return self.iterates

    def _tune(self, method: str, W0: np.ndarray, objective) -> list:
        try:
            from ddg.opt import tune as opt_tune  # type: ignore[attr-defined]
        except ImportError:
            opt_tune = None
        if opt_tune is not None:
            return opt_tune(method, W0, objective, hand(self.s.app.hand_name), self.params())
        return _tune.tune(method, W0, objective, hand(self.s.app.hand_name), self.params())

    def show_iterate(self, k: int) -> None:
        if self.rig is None:
            self.rig = HandRig(self.scene, "/tune/hand", self.s.app.hand_name, color=(230, 120, 60))
        self.rig.set_visible(True)
        W = self.iterates[k][0]
        self.rig.pose(W[-1])
        with self.quiet():
            self.gui_iter.value = k

    def simulate(self) -> dict:
        """Simulate the original and the tuned grasp: predicted vs actual, side by side."""
        from ddg.sim import simulate

        if not self.iterates:
            raise DdgError("run a tuning first")
        c, i = self.s.candidates, self.start
        orig = c.outcome[i]
        if orig is None:
            orig = simulate(self.s.bundle.scene, c.waypoints[i]).outcome
        tuned = simulate(self.s.bundle.scene, self.iterates[-1][0])
        s0, s1 = self.iterates[0][1], self.iterates[-1][1]
        self.outcomes = {"original": orig, "tuned": tuned.outcome, "em": (s0, s1)}
        warn = (
            " — **predicted up, actual down**"
            if s1 > s0 and orig == "success" != tuned.outcome
            else ""
        )
        self.gui_result.content = (
            "| | EM predicted | simulated |\n|---|---|---|\n"
            f"| original | {s0:.3f} | {orig} |\n| tuned | {s1:.3f} | {tuned.outcome} |\n{warn}"
        )
        return self.outcomes
