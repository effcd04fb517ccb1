"""The Replay panel's background jobs: hand–table contacts derived from a stored trial's poses,
a collided grasp's table precheck replayed, and a grasp simulated (or re-simulated) now.
:class:`ReplayJobs` is part of :class:`~ddg_viz.panels.replay.ReplayPanel`.

Design choices:

- Hand–table contacts are not stored (the simulator records hand–object contacts only); they are
  derived in the background by re-posing each frame in the trial's physics model (the first time
  per scene builds that model: seconds to a minute). A ``collided_table`` grasp has no recording
  at all (no physics ran): its table precheck is replayed kinematically instead.
- A job's result is applied only if no other trial was loaded meanwhile (the panel's token), so
  a stale result is dropped; a job's errors become notices.
- Proposals (grasp_id -1) and tuned grasps have no stored trial: "Simulate this grasp" runs
  ``ddg.sim.simulate`` in a background thread; the Tune panel calls ``show_trial``.
"""

from __future__ import annotations

import contextlib
import threading
import time

from ddg.errors import DdgError
from ddg.sim import cause_moment, precheck_sweep, table_contacts


class ReplayJobs:
    """The Replay panel's work off the page's thread, and the status lines it writes."""

    def _background(self, what: str, fn, *args) -> threading.Thread:
        """Run ``fn`` in a thread with the progress bar showing; errors become notices."""

        def run() -> None:
            self.gui_progress.visible = True
            try:
                self.s.guard(what, fn, *args)
            finally:
                with contextlib.suppress(RuntimeError):  # the page left or changed layout
                    self.gui_progress.visible = False

        t = threading.Thread(target=run, daemon=True)
        self.worker = t
        t.start()
        return t

    def wait(self, timeout: float = 120.0) -> None:
        """Wait for the background job (table contacts, simulation) to finish (tests)."""
        t0 = time.monotonic()
        while self.worker is not None and self.worker.is_alive():
            self.worker.join(timeout=0.1)
            if time.monotonic() - t0 > timeout:
                raise DdgError(f"the replay's background job took over {timeout:.0f} s")

    def _background_latest(self, what: str, status: str, compute, apply) -> None:
        """``compute()`` in the background under ``status``; ``apply(result)`` only if no
        other trial was loaded meanwhile (a stale result is dropped)."""
        token = self._token
        self.gui_status.content = status

        def job() -> None:
            out = compute()
            if token == self._token:
                apply(out)

        self._background(what, job)

    def _table_bg(self) -> None:
        if self.s.bundle is None:
            return
        rec, scene = self.recording, self.s.bundle.scene

        def apply(tab) -> None:
            self.table = tab
            if self.cause == "collided_table":
                self.moment = cause_moment(rec, self.cause, table=tab)
                self._show_outcome()
            self._table_status()
            with self._draw_lock, self.s.api.atomic():
                self._plot_setup()
                self._plots()
                self._draw_contacts(self.frame)

        self._background_latest(
            "Table contacts",
            "*Table contacts: deriving them from the recorded poses (the first trial of a "
            "scene builds its physics model: seconds to a minute)…*",
            lambda: table_contacts(scene, rec),
            apply,
        )

    def _precheck_bg(self, waypoints, title, outcome, cause) -> None:
        scene = self.s.bundle.scene

        def apply(sweep) -> None:
            self._set_trial(sweep.recording, title, outcome, cause, sweep.table, kinematic=True)
            if self.moment is not None:
                self.show_frame(self.moment.frame)

        self._background_latest(
            "Table precheck",
            "*Replaying the table precheck (kinematic; the first use of a scene builds its "
            "physics model: seconds to a minute)…*",
            lambda: precheck_sweep(scene, waypoints),
            apply,
        )

    def _table_status(self) -> None:
        tab = self.table
        if tab is None:
            return
        first = tab.first()
        src = (
            "from the precheck sweep"
            if self.kinematic
            else "derived from the recorded poses (the store keeps hand–object contacts only; "
            "table contacts have positions and depth, no force)"
        )
        if first is None:
            self.gui_status.content = f"Table contacts {src}: **the hand never touches the table**."
        else:
            n = int(tab.touching.sum())
            t = float(self.recording.time[first])
            self.gui_status.content = (
                f"Table contacts {src}: **{n} frame(s) touch the table**, first at t = {t:.2f} s "
                f"(frame {first + 1}); red dots in 3D."
            )

    # -- live simulation ---------------------------------------------------------------------

    def _trial(self, waypoints, grasp_type):
        from ddg.sim import simulate

        self.gui_status.content = (
            "*Simulating… (the first trial of a scene also builds its physics model)*"
        )
        return simulate(self.s.bundle.scene, waypoints, grasp_type=grasp_type)

    def simulate_grasp(self) -> dict:
        """Simulate the selected candidate (no stored recording: a proposal) and replay it."""
        i = self.grasp
        if i is None:
            raise DdgError("select a grasp first")
        c = self.s.candidates
        token = self._token
        res = self._trial(c.waypoints[i], int(c.grasp_type[i]))
        if token != self._token:
            return {"outcome": res.outcome, "cause": res.cause}
        title = f"{'grasp ' + str(int(c.grasp_id[i])) if c.grasp_id[i] >= 0 else 'proposal'}"
        self._replay_result(res, f"{title} · simulated now", c.waypoints[i])
        self.s.events.append("replay simulate")
        return {"outcome": res.outcome, "cause": res.cause}

    def _replay_result(self, res, title, waypoints) -> None:
        self.gui_status.content = ""
        if res.recording is not None and res.recording.n_frames:
            self.show_trial(res.recording, title, res.outcome, res.cause)
        elif res.outcome == "collided":
            self.show_trial(None, title, res.outcome, res.cause, waypoints=waypoints)

    def resimulate(self) -> dict:
        """Run the selected grasp's trial again; compare with the stored outcome."""
        i = self.grasp
        if i is None:
            raise DdgError("select a grasp first")
        c = self.s.candidates
        res = self._trial(c.waypoints[i], int(c.grasp_type[i]))
        stored = c.outcome[i]
        agree = stored is None or res.outcome == stored
        self.resim = {"outcome": res.outcome, "cause": res.cause, "stored": stored, "agree": agree}
        self.gui_resim_info.content = (
            f"re-simulated: **{res.outcome}**"
            + (f" ({res.cause})" if res.cause else "")
            + f" · stored: {stored or '—'} · "
            + ("agrees ✓" if agree else "**disagrees ✗**")
        )
        self._replay_result(res, "re-simulated now", c.waypoints[i])
        return self.resim
