"""Tune: GA1–3 / SA1–3 from ``ddg.opt`` on an EM checkpoint (paper defaults editable), run in the
background with a real progress count and a Cancel, the original grasp as a translucent ghost and
the iterate drawn with its displacement magnified, the EM score and the true displacement per
iteration, and the simulated outcome of the tuned grasp next to the original's.

Design choices:

* The paper's step sizes move a grasp by a fraction of a millimetre: drawn at true size, the
  iterate covers the original. The iterate is drawn at ``original + N · (iterate − original)``
  (``ddg.opt.magnify``; "auto" picks the smallest N making it at least 2.5 cm), labelled as
  magnified, while the readout gives the true move in mm and degrees (``ddg.opt.displacement``).
* Parameters are text fields, read with ``ddg_viz._inputs.read_number`` when Run is pressed:
  viser's number input drops what it cannot parse and clamps on blur ("1e9" arrives as 19,
  "1.5" in a whole-number field as 15, 5000 as the maximum), so the server would never see the
  mistake. A text field delivers what was typed; a bad value is one notification and nothing
  runs. Each field's range is in its hint and in the folder's caption.
"""

from __future__ import annotations

import dataclasses
import inspect
import threading
import time

import numpy as np

from ddg.em import to_camera_frame, to_world_frame
from ddg.errors import DdgError
from ddg.opt import (
    GA_METHODS,
    MAGNIFICATIONS,
    METHODS,
    Displacement,
    GAConfig,
    Progress,
    SAConfig,
    TableCollision,
    TuneResult,
    displacement,
    gradient_ascent,
    magnify,
    simulated_annealing,
    suggest_magnification,
    tune_top,
)
from ddg_viz._hands import HandRig, hand, posed_meshes
from ddg_viz._inputs import read_number
from ddg_viz._render import NO_SHADOWS
from ddg_viz.panels._base import Panel

LABELS = tuple(m.upper() for m in METHODS)
_SERIES = ({"label": "iteration"}, {"label": "EM score", "stroke": "#d62728", "width": 2})
AUTO = "auto"
MAGNIFY_OPTIONS = (AUTO, *(str(f) for f in MAGNIFICATIONS))
GHOST_OPACITY = 0.35
ITERATE_COLOR = (245, 100, 20)
GHOST_COLOR = (110, 120, 140)
_UPDATE_S = 0.05
"""Least time between two progress updates sent to the page (the last one always goes)."""

#: (lo, hi, whole number, unit) of each tuner parameter: the ranges the page accepts.
RANGES = {
    "ga": {
        "iterations": (1, 1000, True, "steps"),
        "lr_position": (0.0, 0.1, False, "m per unit gradient"),
        "lr_joint": (0.0, 1.0, False, "rad per unit gradient"),
    },
    "sa": {
        "iterations": (1, 100, True, "iterations"),
        "perturbations": (1, 500, True, "moves per iteration"),
        "temperature": (1e-6, 10.0, False, "success probability"),
        "cooling": (0.01, 1.0, False, "factor per iteration"),
        "patience": (1, 100, True, "iterations"),
        "sigma_position": (0.0, 0.05, False, "m"),
        "sigma_scale": (0.0, 0.5, False, "scale factor"),
    },
}
SEED_RANGE = (0, 2**31 - 1)
INTRO = (
    "**Tune a grasp against the EM** ranking in *Compare*: the selected candidate, or (none "
    "selected) the EM's top one. Grey ghost: the original; orange: the iterate, its move "
    "**magnified** (the paper's steps move a grasp by about a millimetre)."
)


def _fields(config_cls) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(config_cls) if f.name != "method"]


def _fmt(x: float) -> str:
    return f"{x:g}"


class TunePanel(Panel):
    key, title, tab = "tune", "Tune", "Tune"

    def build(self) -> None:
        self.gui_intro = self.gui.add_markdown(INTRO)
        init = self.s.layout.tune_method.upper()
        self.gui_method = self.gui.add_dropdown(
            "Method",
            LABELS,
            initial_value=init if init in LABELS else LABELS[0],
            hint="GA1 positions · GA2 joints · GA3 both (gradient ascent); "
            "SA1 positions · SA2 final joints · SA3 both (simulated annealing)",
        )
        self.gui_ga = self._params("GA parameters (paper defaults)", GAConfig, "ga")
        self.gui_sa = self._params("SA parameters (paper defaults)", SAConfig, "sa")
        lo, hi = SEED_RANGE
        self.gui_seed = self.gui.add_text(
            "SA seed", "0", hint=f"whole number {lo} to {hi}; the same seed, the same SA run"
        )
        self.gui_run = self.gui.add_button("Run", hint="tune with the method and parameters above")
        self.gui_cancel = self.gui.add_button(
            "Cancel", disabled=True, color="red", hint="stop after the current iteration"
        )
        self.gui_progress = self.gui.add_progress_bar(0.0, visible=False)
        self.gui_status = self.gui.add_markdown("")
        self.gui_magnify = self.gui.add_dropdown(
            "Magnify displacement ×N",
            MAGNIFY_OPTIONS,
            initial_value=AUTO,
            hint="draw the iterate at original + N·(iterate − original), wrist pose and joints; "
            "auto: the smallest of 1, 10, 50, 200 that makes the move at least 2.5 cm",
        )
        self.gui_iter = self.gui.add_slider("Iterate", 0, 1, 1, 0, disabled=True)
        self.gui_readout = self.gui.add_markdown("")
        self.gui_plot = self.gui.add_uplot(
            (np.zeros(1), np.full(1, np.nan)),
            _SERIES,
            title="EM score per iteration",
            scales={"x": {"time": False}},
            aspect=1.6,
        )
        self.gui_sim = self.gui.add_button("Simulate tuned grasp", disabled=True)
        self.gui_replay = self.gui.add_button("Replay tuned trial", disabled=True)
        self.gui_result = self.gui.add_markdown("")
        self.result: TuneResult | None = None
        self.path_world: np.ndarray | None = None
        self.drawn_world: np.ndarray | None = None
        self.moved: Displacement | None = None
        self.factor: int = 1
        self.start: int | None = None
        self.view_id: int | None = None
        self.outcomes: dict | None = None
        self.tuned_trial = None
        self.progress: list[tuple[int, int]] = []
        self.rig: HandRig | None = None
        self.ghost = None
        self.label = None
        self.worker: threading.Thread | None = None
        self._cancel = threading.Event()
        self._last_update = 0.0

        self.gui_run.on_click(lambda _e: self._bg(self.run))
        self.gui_cancel.on_click(lambda _e: self.cancel())
        self.gui_sim.on_click(lambda _e: self._bg(self.simulate))
        self.gui_replay.on_click(lambda _e: self.s.guard("Replay tuned trial", self.replay_tuned))

        @self.gui_iter.on_update
        def _(_e) -> None:
            if not self._quiet and self.path_world is not None:
                self.show_iterate(int(self.gui_iter.value))

        @self.gui_magnify.on_update
        def _(_e) -> None:
            if not self._quiet and self.path_world is not None:
                self.s.guard("Magnify", self._magnify_and_show)

    def _params(self, title: str, config_cls, family: str) -> dict:
        handles = {}
        with self.gui.add_folder(title, expand_by_default=False):
            ranges = []
            for f in _fields(config_cls):
                lo, hi, whole, unit = RANGES[family][f.name]
                kind = "whole number" if whole else "number"
                handles[f.name] = self.gui.add_text(
                    f.name,
                    _fmt(f.default),
                    hint=f"{kind} {_fmt(lo)} to {_fmt(hi)} ({unit}); the paper's value: "
                    f"{_fmt(f.default)}",
                )
                ranges.append(f"{f.name} {_fmt(lo)}–{_fmt(hi)}")
            self.gui.add_markdown("<small>Accepted: " + " · ".join(ranges) + "</small>")
        return handles

    def _bg(self, fn) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify("Tune", "already running for this page (Cancel stops it)")
            return
        self.worker = threading.Thread(target=lambda: self.s.guard("Tune", fn), daemon=True)
        self.worker.start()

    @property
    def method(self) -> str:
        """The selected method as ``ddg.opt`` spells it ("ga1" … "sa3")."""
        return str(self.gui_method.value).lower()

    def configs(self) -> tuple[GAConfig, SAConfig]:
        """The panel's GA and SA parameters, each checked against :data:`RANGES` (one
        DdgError naming the field, the value and the range for the first bad one)."""

        def read(config_cls, handles, family, method):
            vals = {}
            for f in _fields(config_cls):
                lo, hi, whole, _unit = RANGES[family][f.name]
                label = f"{family.upper()} {f.name}"
                vals[f.name] = read_number(handles[f.name], label, lo, hi, integer=whole)
            return config_cls(method=method, **vals)

        ga = read(GAConfig, self.gui_ga, "ga", self.method if self.method in GA_METHODS else "ga3")
        sa = read(SAConfig, self.gui_sa, "sa", "sa3" if self.method in GA_METHODS else self.method)
        return ga, sa

    def seed(self) -> int:
        return read_number(self.gui_seed, "SA seed", *SEED_RANGE, integer=True)

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self._cancel.set()  # a run for the previous scene stops and is discarded
        self.result, self.path_world, self.drawn_world, self.moved = None, None, None, None
        self.outcomes, self.start, self.tuned_trial = None, None, None
        self.gui_result.content = self.gui_readout.content = self.gui_status.content = ""
        self.gui_sim.disabled = self.gui_replay.disabled = True
        self.gui_iter.disabled = True
        self._hide()

    def close(self) -> None:
        self._cancel.set()

    def _hide(self) -> None:
        if self.rig is not None:
            self.rig.set_visible(False)
        for node in (self.ghost, self.label):
            if node is not None:
                node.visible = False

    # -- running -----------------------------------------------------------------------------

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
                f"{scorer.name!r}: pick one of {', '.join(loaded)} in the Compare tab"
            )
        raise DdgError(
            f"tuning needs an EM checkpoint as objective, and none is loaded (ranker "
            f"{scorer.name!r}); start ddg-viz with --em DIR holding a .safetensors checkpoint"
        )

    def cancel(self) -> None:
        """Ask a running tuning to stop after its current iteration."""
        self._cancel.set()
        if self.worker is not None and self.worker.is_alive():
            self.gui_status.content = "cancelling after the current iteration …"

    def _on_progress(self, p: Progress) -> None:
        self.progress.append((p.iteration, p.total))
        now = time.monotonic()
        if now - self._last_update < _UPDATE_S and p.iteration < p.total:
            return
        self._last_update = now
        self.gui_progress.value = 100.0 * p.iteration / max(p.total, 1)
        self.gui_status.content = f"iteration {p.iteration} / {p.total} · EM {p.score:.4f}"

    def run(self, animate_s: float = 1.5) -> TuneResult:
        """Tune the selected candidate, or (none selected) the EM's top one on its view via
        ``ddg.opt.tune_top``, as the paper does; iterates are in that view's camera frame.
        Every parameter is checked before anything runs."""
        s = self.s
        scorer = self._scorer()
        ga, sa = self.configs()
        rng = self.seed()
        c, b, h = s.candidates, s.bundle, hand(s.app.hand_name)
        i = int(s.top(1)[0]) if s.selected is None else s.selected
        v = int(c.view_id[i])
        T = b.view(v).T_world_cam
        feats = scorer.features(b, v)
        total = ga.iterations if self.method in GA_METHODS else sa.iterations
        hooks = {"progress": self._on_progress, "cancel": self._cancel.is_set}
        self._cancel.clear()
        self.progress = []
        self._last_update = 0.0
        self.gui_status.content = f"iteration 0 / {total}"
        self.gui_progress.value = 0.0
        self.gui_progress.visible = True
        self.gui_cancel.disabled = False
        self.gui_run.disabled = True
        try:
            if s.selected is None:
                sel = np.flatnonzero(c.view_id == v)
                w_cam = to_camera_frame(c.waypoints[sel], T)
                res = tune_top(self.method, scorer.ranker, feats, w_cam, c.grasp_type[sel], h,
                               T, ga=ga, sa=sa, rng=rng, **hooks)  # fmt: skip
                dist = np.abs(w_cam - res.path[0]).reshape(len(sel), -1).max(axis=1)
                i = int(sel[np.argmin(dist)])  # the start tune_top chose
            else:
                w_cam = to_camera_frame(c.waypoints[i], T)
                objective = scorer.ranker.objective(feats)
                n_types = scorer.ranker.config.n_types
                gtype = int(c.grasp_type[i])
                if self.method in GA_METHODS:
                    res = gradient_ascent(objective, w_cam, gtype, h, ga, n_types, **hooks)
                else:
                    res = simulated_annealing(objective, w_cam, gtype, h, TableCollision(h, T),
                                              sa, rng, n_types, **hooks)  # fmt: skip
        finally:
            self.gui_progress.visible = False
            self.gui_cancel.disabled = True
            self.gui_run.disabled = False
        if s.bundle is not b:
            raise DdgError("another scene was opened while tuning; the result was discarded")
        self.result, self.start, self.view_id, self.outcomes = res, i, v, None
        self.tuned_trial = None
        self.gui_replay.disabled = True
        self.path_world = to_world_frame(res.path, T)
        self.moved = displacement(self.path_world[0], self.path_world)
        self._magnify()
        self.gui_plot.data = (np.arange(len(res.scores), dtype=np.float64), res.scores)
        with self.quiet():
            self.gui_iter.max = max(res.n_iterations, 1)
        self.gui_iter.disabled = False
        self.gui_sim.disabled = False
        self.gui_status.content = self._status(res, total)
        self.gui_result.content = self._summary(res, i, v)
        self._draw_ghost()
        pause = animate_s / max(len(self.path_world), 1)
        for k in range(len(self.path_world)):  # the iterates, animated on the hand
            self.show_iterate(k)
            time.sleep(pause)
        s.events.append(f"tune {res.method.upper()}" + (" cancelled" if res.cancelled else ""))
        record = s.panels.get("record")
        if hasattr(record, "describe"):  # its "Will record" line now names the iterates
            record.describe()
        return res

    def _status(self, res: TuneResult, total: int) -> str:
        n = res.n_iterations
        if res.cancelled:
            return f"**cancelled** at iteration {n} / {total}: the {n + 1} iterates so far are kept"
        if res.stopped_early:
            return f"done: iteration {n} / {total} (stopped early: no better score for a while)"
        return f"done: iteration {n} / {total}"

    def _summary(self, res: TuneResult, i: int, v: int) -> str:
        extra = ""
        if res.method not in GA_METHODS:
            extra = f", {res.rejected_collisions} moves rejected (table)"
            extra += ", stopped early" if res.stopped_early else ""
        extra += " — **cancelled**, partial result" if res.cancelled else ""
        m = self.moved
        return (
            f"{res.method.upper()} from candidate {i} (view {v}): EM {res.start_score:.4f} → "
            f"{res.score:.4f} in {res.n_iterations} iterations{extra}. The last iterate moved "
            f"{m.position_mm[-1]:.2f} mm, wrist {m.rotation_deg[-1]:.2f}°, joints up to "
            f"{m.joint_deg[-1]:.2f}°."
        )

    # -- drawing -----------------------------------------------------------------------------

    def _magnify(self) -> None:
        """``drawn_world``: the iterates at the chosen magnification (joints within limits)."""
        h = hand(self.s.app.hand_name)
        choice = str(self.gui_magnify.value)
        self.factor = suggest_magnification(self.moved) if choice == AUTO else int(choice)
        self.drawn_world = magnify(self.path_world[0], self.path_world, self.factor, h.lower,
                                   h.upper)  # fmt: skip

    def _magnify_and_show(self) -> None:
        self._magnify()
        self.show_iterate(int(self.gui_iter.value))

    def _draw_ghost(self) -> None:
        mesh = posed_meshes(self.s.app.hand_name, self.path_world[0][-1:])[0]
        self.ghost = self.scene.add_mesh_simple(
            "/tune/ghost",
            np.asarray(mesh.vertices, np.float32),
            np.asarray(mesh.faces, np.uint32),
            color=GHOST_COLOR,
            opacity=GHOST_OPACITY,
            **NO_SHADOWS,
        )

    def show_iterate(self, k: int) -> None:
        """Draw iterate ``k`` (magnified) over the ghost and say how far it truly moved."""
        if self.rig is None:
            self.rig = HandRig(self.scene, "/tune/hand", self.s.app.hand_name, color=ITERATE_COLOR)
        self.rig.set_visible(True)
        w = self.drawn_world[k][-1]
        self.rig.pose(w)
        scale = "true size" if self.factor == 1 else f"×{self.factor} (magnified)"
        text, where = f"iterate {k} · move {scale}", tuple(w[:3] + [0.0, 0.0, 0.06])
        if self.label is None:
            self.label = self.scene.add_label("/tune/label", text, position=where)
        else:
            self.label.text, self.label.position, self.label.visible = text, where, True
        with self.quiet():
            self.gui_iter.value = k
        m, res = self.moved, self.result
        n = res.n_iterations
        d = res.scores[k] - res.scores[0]
        self.gui_readout.content = (
            f"**iterate {k} / {n}** · EM {res.scores[k]:.4f} ({d:+.4f}) · true move "
            f"{m.position_mm[k]:.3f} mm, wrist {m.rotation_deg[k]:.3f}°, joints up to "
            f"{m.joint_deg[k]:.3f}° · drawn at {scale}"
        )

    # -- simulation and replay ---------------------------------------------------------------

    def simulate(self) -> dict:
        """Simulate the original and the tuned grasp: predicted vs actual, side by side; the
        tuned trial's recording is kept for "Replay tuned trial"."""
        from ddg.sim import simulate

        if self.result is None:
            raise DdgError("run a tuning first")
        b, c, i = self.s.bundle, self.s.candidates, self.start
        orig = c.outcome[i]
        if orig is None:
            orig = simulate(b.scene, c.waypoints[i]).outcome
        tuned_world = to_world_frame(self.result.waypoints, b.view(self.view_id).T_world_cam)
        trial = simulate(b.scene, tuned_world)
        tuned = trial.outcome
        s0, s1 = self.result.start_score, self.result.score
        self.outcomes = {"original": orig, "tuned": tuned, "em": (s0, s1)}
        gid = int(c.grasp_id[i])
        name = f"grasp {gid}" if gid >= 0 else f"candidate {i}"
        self.tuned_trial = {
            "recording": trial.recording,
            "title": f"{self.result.method.upper()}-tuned {name}",
            "outcome": tuned,
            "cause": trial.cause,
            "waypoints": tuned_world,
        }
        warn = ""
        if s1 > s0 and orig == "success" and tuned != "success":
            warn = " — **predicted up, actual down**"
        cause = f" ({trial.cause})" if trial.cause else ""
        self.gui_result.content = (
            "| | EM predicted | simulated |\n|---|---|---|\n"
            f"| original | {s0:.4f} | {orig} |\n| tuned | {s1:.4f} | {tuned}{cause} |\n{warn}"
        )
        recorded = trial.recording is not None and trial.recording.n_frames > 0
        self.gui_replay.disabled = not (recorded or tuned == "collided")
        if self.gui_replay.disabled:
            self.gui_result.content += "\n\n*The tuned trial left no recording to replay.*"
        self.s.events.append("simulate tuned")
        return self.outcomes

    def replay_tuned(self) -> bool:
        """Hand the tuned trial to the Replay panel (``show_trial``); False, and a line in the
        page saying so, when the Replay panel of this build cannot show it."""
        t = self.tuned_trial
        if t is None:
            raise DdgError("simulate the tuned grasp first")
        replay = self.s.panels.get("replay")
        if replay is None or not hasattr(replay, "show_trial"):
            self.gui_result.content += (
                "\n\n*Replaying a tuned grasp needs the Replay panel's `show_trial`, which this "
                "build does not have yet.*"
            )
            return False
        args = (t["recording"], t["title"], t["outcome"], t["cause"])
        if "waypoints" in inspect.signature(replay.show_trial).parameters:
            replay.show_trial(*args, waypoints=t["waypoints"])  # a collided trial's precheck
        else:
            replay.show_trial(*args)
        self.s.notify("Replay tuned trial", f"{t['title']} is in the Replay tab")
        self.s.events.append("replay tuned")
        return True
