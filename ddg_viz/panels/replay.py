"""Replay: a grasp's trial on a timeline — the hand (see-through or hidden), the object, contact
forces per finger, hand–table contacts, plots over time and the failure cause at the moment it
happened; a live "Re-simulate" says whether the simulator still agrees with the store.

The panel loads trials and plays them; it draws them with :mod:`ddg_viz.panels.replay_draw` and
runs its background jobs (table contacts, precheck, simulation) with
:mod:`ddg_viz.panels.replay_jobs`.

Design choices:

- Every number drawn comes from ``ddg.sim`` (:mod:`ddg.sim._timeline`, :mod:`ddg.sim._contacts`):
  phases, per-finger force, object height, table contacts, the cause moment and its sentence.
  These modules only draw.
- Default speed :data:`DEFAULT_SPEED` = 0.25× (slow motion): the stored trials last 0.75–4 s of
  simulated time (a 37-frame failure ≈ 1.1 s), so a failure plays in ≈ 4.5 s and a 4 s success
  in ≈ 16 s; approach and closing, where grasps fail, take ≈ 3 s. Between recorded frames
  (≈ 33 Hz) the hand and object are interpolated (``TrialRecording.pose_at``), so slow motion is
  smooth; contacts are those of the last frame at or before the shown time.
- The replay hand is see-through by default (:data:`HAND_OPACITY`) so the contacts inside the
  fingers stay visible; "Show hand" hides it.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ddg.errors import DdgError
from ddg.sim import OUTCOME_TEXT, PHASES, cause_moment, explain_cause, finger_contacts
from ddg_viz._hands import HandRig, hand
from ddg_viz._render import NO_SHADOWS
from ddg_viz.panels._base import Panel
from ddg_viz.panels.replay_draw import ReplayDrawing, force_rgb
from ddg_viz.panels.replay_jobs import ReplayJobs

SPEEDS = {"0.1×": 0.1, "0.25×": 0.25, "0.5×": 0.5, "1× (real time)": 1.0, "2×": 2.0}
"""Playback speed labels → simulated seconds per wall-clock second."""
DEFAULT_SPEED = "0.25×"
HAND_OPACITY = 0.35
"""Default opacity of the replay hand (0 invisible … 1 opaque)."""
FPS = 30.0
"""Playback updates per wall-clock second."""


def _nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 5 × 10^k at or above x (at least 1)."""
    x = max(float(x), 1.0)
    e = 10 ** np.floor(np.log10(x))
    return float(next(m * e for m in (1, 2, 5, 10) if m * e >= x - 1e-9))


class ReplayPanel(ReplayDrawing, ReplayJobs, Panel):
    key, title, tab = "replay", "Replay", "Replay"

    def build(self) -> None:
        g = self.gui
        self.gui_info = g.add_markdown("*Select a grasp to replay its trial.*")
        self.gui_outcome = g.add_markdown("")
        self.gui_jump = g.add_button("Jump to that moment", disabled=True, visible=False)
        self.gui_simulate = g.add_button(
            "Simulate this grasp",
            visible=False,
            hint="run the trial (ddg.sim.simulate) for a grasp without a stored recording",
        )
        self.gui_progress = g.add_progress_bar(0.0, visible=False, animated=True)
        self.gui_status = g.add_markdown("")
        # timeline
        self.gui_time = g.add_markdown("")
        self.gui_strip = g.add_html("")
        self.gui_frame = g.add_slider("Frame", 0, 1, 1, 0, disabled=True)
        self.gui_play = g.add_button("Play / pause", disabled=True)
        self.gui_step = g.add_button_group("Step", ("◀", "▶"))
        self.gui_speed = g.add_dropdown(
            "Speed",
            tuple(SPEEDS),
            initial_value=DEFAULT_SPEED,
            hint="simulated seconds per second; 0.25× plays a 1 s trial in 4 s",
        )
        # what is drawn
        with g.add_folder("Show"):
            self.gui_hand = g.add_checkbox("Show hand", self.layer("replay"))
            self.gui_opacity = g.add_slider(
                "Hand opacity", 0.05, 1.0, 0.05, HAND_OPACITY, hint="see-through hand: 1 opaque"
            )
            self.gui_contacts = g.add_checkbox("Contacts", self.layer("contacts"))
            self.gui_labels = g.add_checkbox("Finger labels", True)
            self.gui_table = g.add_checkbox("Table contacts", True)
            self.gui_legend = g.add_html("")
        self.gui_fingers = g.add_html("")
        self.gui_plot_force = g.add_uplot(
            (np.zeros(2), np.zeros(2)),
            ({"label": "t (s)"}, {"label": "—"}),
            title="Contact force per finger (N)",
            aspect=1.6,
        )
        self.gui_plot_height = g.add_uplot(
            (np.zeros(2), np.zeros(2)),
            ({"label": "t (s)"}, {"label": "—"}),
            title="Height above start (m)",
            aspect=1.8,
        )
        self.gui_plot_touch = g.add_uplot(
            (np.zeros(2), np.zeros(2)),
            ({"label": "t (s)"}, {"label": "—"}),
            title="Who touches what (a line = in contact)",
            aspect=1.8,
        )
        self.gui_resim = g.add_button("Re-simulate", disabled=True)
        self.gui_resim_info = g.add_markdown("")

        self.recording = None
        self.grasp = None
        self.frame = 0
        self.time = 0.0
        self.playing = False
        self.updates = 0
        self.title = ""
        self.outcome: str | None = None
        self.cause: str | None = None
        self.moment = None
        self.table = None
        self.kinematic = False
        self.fingers = None
        self.resim = None
        self.rig: HandRig | None = None
        self.rig_hand = self.s.app.hand_name
        """The hand of the trial shown (the store's, or the Teach workspace's)."""
        self.trial_object = None
        """(key, object-frame mesh) of the trial's object when not the open scene's."""
        self.object_frame = None
        self._object_scene = None
        self._nodes: dict = {}
        self._draw_lock = threading.RLock()
        self._plot_data: dict = {}
        self.force_hi = 10.0
        self._token = 0
        self.worker: threading.Thread | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._legend()

        @self.gui_frame.on_update
        def _(_e) -> None:
            if not self._quiet:
                self.s.guard("Replay", self.show_frame, int(self.gui_frame.value))

        self.gui_play.on_click(lambda _e: self.s.guard("Play", self.toggle))
        self.gui_step.on_click(
            lambda _e: self.s.guard("Step", self.step, 1 if self.gui_step.value == "▶" else -1)
        )
        self.gui_jump.on_click(lambda _e: self.s.guard("Jump", self.jump))
        self.gui_resim.on_click(lambda _e: self._background("Re-simulate", self.resimulate))
        self.gui_simulate.on_click(lambda _e: self._background("Simulate", self.simulate_grasp))

        @self.gui_hand.on_update
        def _(_e) -> None:
            if self.rig is not None:
                self.rig.set_visible(bool(self.gui_hand.value) and self.recording is not None)

        @self.gui_opacity.on_update
        def _(_e) -> None:
            if self.rig is not None and not self._quiet:
                self.rig.set_opacity(float(self.gui_opacity.value))

        for box in (self.gui_contacts, self.gui_labels, self.gui_table):
            box.on_update(lambda _e: self._redraw())

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self.pause()
        self._token += 1
        self.recording = self.grasp = self.table = self.moment = None
        self._clear_contacts()
        if self.rig is not None:
            self.rig.set_visible(False)
        if self.object_frame is not None:
            self.object_frame.remove()
            self.object_frame = None
        self._show_empty("*Select a grasp to replay its trial.*")

    def on_select(self) -> None:
        self.s.guard("Replay", self.load, self.s.selected)

    # -- loading -----------------------------------------------------------------------------

    def load(self, i: int) -> None:
        """Load candidate ``i``'s stored trial (a ``collided_table`` grasp: its table precheck,
        replayed kinematically in the background) and show its first frame."""
        self.pause()
        c = self.s.candidates
        gid = int(c.grasp_id[i])
        self.grasp = i
        self.resim = None
        self.gui_resim_info.content = ""
        self.gui_resim.disabled = False
        rec = None
        if gid >= 0:
            rec = self.s.app.require_dataset().grasp_arrays(gid)["recording"]
        name = f"grasp {gid}" if gid >= 0 else f"proposal #{i} (not in the store)"
        outcome, cause = c.outcome[i], c.cause[i]
        if rec is not None and rec.n_frames:
            self.show_trial(rec, f"{name} · stored trial", outcome, cause)
            return
        self._token += 1
        self.recording = None
        self._hide_scene_nodes()
        if outcome == "collided":
            self._show_empty(f"**{name}** · {self._outcome_words(outcome, cause)}")
            self._precheck_bg(c.waypoints[i], f"{name} · table precheck", outcome, cause)
            return
        what = "unsimulated" if outcome is None else f"{outcome}, no stored recording"
        self._show_empty(
            f"**{name}** · {what}. *Simulate this grasp* runs its trial here (a few seconds; "
            "the first trial of a scene also builds its physics model)."
        )
        self.gui_simulate.visible = True

    def show_trial(
        self,
        recording,
        title: str,
        outcome: str | None,
        cause: str | None,
        waypoints=None,
        hand_name: str | None = None,
        trial_object=None,
    ) -> None:
        """Replay a trial: ``recording`` (a TrialRecording) under ``title`` with its outcome and
        cause (the Tune panel shows a tuned grasp's trial here). A collided trial has no
        recording: pass its ``waypoints`` (W, 7 + D) to replay its table precheck instead.
        ``hand_name`` is the trial's hand when it is not the store's (the Teach workspace's);
        such a trial's hand–table contacts are not derived (the scene's model holds the store's
        hand). ``trial_object`` is ``(key, mesh in the object frame)`` of an object that is not
        the open scene's (a Teach library object or upload); its trial draws that mesh."""
        other = (hand_name is not None and hand_name != self.s.app.hand_name) or (
            trial_object is not None
        )
        if recording is None or recording.n_frames == 0:
            if other:
                self._token += 1
                self._show_empty(f"**{title}** · {self._outcome_words(outcome, cause)}")
                return
            if outcome == "collided" and waypoints is not None:
                self._token += 1
                self._show_empty(f"**{title}** · {self._outcome_words(outcome, cause)}")
                self._precheck_bg(np.asarray(waypoints), title, outcome, cause)
                return
            raise DdgError(f"{title}: the trial has no recording to replay (outcome {outcome})")
        self._set_trial(recording, title, outcome, cause, table=None, kinematic=False,
                        hand_name=hand_name, trial_object=trial_object)  # fmt: skip
        if not other:
            self._table_bg()

    def _set_trial(
        self, rec, title, outcome, cause, table, kinematic, hand_name=None, trial_object=None
    ) -> None:
        self.pause()
        self._token += 1
        self.trial_object = trial_object
        hand_name = hand_name or self.s.app.hand_name
        if self.rig is not None and hand_name != self.rig_hand:
            self.rig.remove()
            self.rig = None
        self.rig_hand = hand_name
        h = hand(hand_name)
        self.recording, self.title = rec, title
        self.outcome, self.cause = outcome, cause
        self.table, self.kinematic = table, kinematic
        self.fingers = finger_contacts(rec, h)
        self.force_hi = _nice_ceiling(float(rec.contact_force.max(initial=0.0)))
        self.moment = None
        if cause is not None and (cause != "collided_table" or table is not None):
            self.moment = cause_moment(rec, cause, table=table)
        self.gui_simulate.visible = False
        self.gui_info.content = (
            f"**{title}** · {self._outcome_words(outcome, cause)} · {rec.n_frames} frames, "
            f"{float(rec.time[-1]):.2f} s simulated"
            + (" · *kinematic: no physics ran*" if kinematic else "")
        )
        self._show_outcome()
        with self.quiet():
            self.gui_frame.max = max(rec.n_frames - 1, 1)
            self.gui_frame.value = 0
        self.gui_frame.disabled = rec.n_frames < 2
        self.gui_play.disabled = rec.n_frames < 2
        self._legend()
        self._ensure_nodes()
        self._table_status()
        self._plot_setup()
        self.show_frame(0)
        gm = self.s.panels.get("gm")
        if gm is not None:  # the selected hand's static pose would hide the replayed one
            gm.set_replaying(True)

    def _outcome_words(self, outcome, cause) -> str:
        if outcome is None:
            return "unsimulated"
        return f"**{outcome}**" + (f" ({cause})" if cause else "")

    def _show_outcome(self) -> None:
        o, c, m = self.outcome, self.cause, self.moment
        if c is None:
            self.gui_outcome.content = OUTCOME_TEXT.get(o, "") if o else ""
            self.gui_jump.visible = False
            return
        text = f"**Why it failed — {c}:** {explain_cause(c)}"
        if m is not None:
            text += (
                f"  \n**When:** t = {m.time:.2f} s (frame {m.frame + 1}, {m.phase}): {m.reason}."
            )
        elif c == "collided_table":
            text += "  \n*Finding the moment: replaying the table precheck…*"
        self.gui_outcome.content = text
        self.gui_jump.visible = True
        self.gui_jump.disabled = m is None

    def _show_empty(self, info: str) -> None:
        self.pause()
        self.recording = None
        self.moment = None
        self.gui_info.content = info
        self.gui_outcome.content = ""
        self.gui_jump.visible = False
        self.gui_simulate.visible = False
        self.gui_time.content = ""
        self.gui_strip.content = ""
        self.gui_fingers.content = ""
        self.gui_status.content = ""
        self.gui_frame.disabled = self.gui_play.disabled = True
        self._plot_data = {}
        for plot in (self.gui_plot_force, self.gui_plot_height, self.gui_plot_touch):
            plot.data = (np.zeros(2), np.full(2, np.nan))
            plot.series = ({"label": "t (s)"}, {"label": "no trial"})
        self._hide_scene_nodes()
        gm = self.s.panels.get("gm")
        if gm is not None:
            gm.set_replaying(False)

    def _hide_scene_nodes(self) -> None:
        self._clear_contacts()
        if self.rig is not None:
            self.rig.set_visible(False)
        if self.object_frame is not None:
            self.object_frame.visible = False

    def _ensure_nodes(self) -> None:
        if self.rig is None:
            self.rig = HandRig(
                self.scene,
                "/replay/hand",
                self.rig_hand,
                opacity=float(self.gui_opacity.value),
            )
        self.rig.set_visible(bool(self.gui_hand.value))
        if self.trial_object is not None:
            key, mesh = self.trial_object
        else:
            key = self.s.bundle
            mesh = key.object_mesh_local if key is not None else None
        if self.object_frame is not None and self._object_scene is key:
            self.object_frame.visible = True
            return
        if self.object_frame is not None:
            self.object_frame.remove()
            self.object_frame = None
        if mesh is not None:
            self.object_frame = self.scene.add_frame("/replay/object", show_axes=False)
            self.scene.add_mesh_simple(
                "/replay/object/mesh",
                mesh.vertices.astype(np.float32),
                mesh.faces.astype(np.uint32),
                color=(120, 140, 200),
                **NO_SHADOWS,
            )
            self._object_scene = key

    # -- playback ----------------------------------------------------------------------------

    def step(self, d: int) -> None:
        self.pause()
        self.show_frame(self.frame + d)

    def jump(self) -> None:
        """Show the frame where the failure cause became true."""
        if self.moment is None:
            raise DdgError("this trial has no failure moment to jump to (a success, or none yet)")
        self.pause()
        self.show_frame(self.moment.frame)

    def toggle(self) -> None:
        self.pause() if self.playing else self.play()

    def play(self) -> None:
        if self.recording is None:
            raise DdgError("no recording loaded: select a grasp with a stored trial")
        if self.frame >= self.recording.n_frames - 1:
            self.frame = 0
        self.pause()
        self.playing = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def pause(self) -> None:
        self.playing = False
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._thread = None

    def _run(self) -> None:
        rec = self.recording
        t = float(rec.time[self.frame])
        t_end = float(rec.time[-1])
        last = time.perf_counter()
        while not self._stop.wait(1 / FPS):
            now = time.perf_counter()
            t = min(t + (now - last) * SPEEDS.get(self.gui_speed.value, 0.25), t_end)
            last = now
            if rec is not self.recording:
                break
            self.s.guard("Replay", self._show, rec.frame_at(t), t)
            if t >= t_end:
                break
        self.playing = False
        if rec is self.recording:
            self.s.guard("Replay", self._plots)  # the "now" line where playback stopped

    def close(self) -> None:
        self._token += 1
        self.pause()


__all__ = ["DEFAULT_SPEED", "PHASES", "SPEEDS", "ReplayPanel", "force_rgb"]
