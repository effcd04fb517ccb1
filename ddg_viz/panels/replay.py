"""Replay: a grasp's trial on a timeline — the hand (see-through or hidden), the object, contact
forces per finger, hand–table contacts, plots over time and the failure cause at the moment it
happened; a live "Re-simulate" says whether the simulator still agrees with the store.

Design choices:

- Every number drawn comes from ``ddg.sim`` (:mod:`ddg.sim._timeline`): phases, per-finger force,
  object height, table contacts, the cause moment and its sentence. This module only draws.
- Default speed :data:`DEFAULT_SPEED` = 0.25× (slow motion): the stored trials last 0.75–4 s of
  simulated time (a 37-frame failure ≈ 1.1 s), so a failure plays in ≈ 4.5 s and a 4 s success
  in ≈ 16 s; approach and closing, where grasps fail, take ≈ 3 s. Between recorded frames
  (≈ 33 Hz) the hand and object are interpolated (``TrialRecording.pose_at``), so slow motion is
  smooth; contacts are those of the last frame at or before the shown time.
- The replay hand is see-through by default (:data:`HAND_OPACITY`) so the contacts inside the
  fingers stay visible; "Show hand" hides it.
- Contact arrows end at the contact point and point into the object along the contact normal:
  colour = normal force on :data:`FORCE_RAMP` from 0 to the trial's largest force (colour bar
  in newtons), length = :data:`ARROW_M_PER_N` per newton, capped at :data:`ARROW_CAP_M`; the dot
  at an arrow's tail has its finger's colour (:data:`FINGER_RGB`).
- Hand–table contacts are not stored (the simulator records hand–object contacts only); they are
  derived in the background by re-posing each frame in the trial's physics model (the first time
  per scene builds that model: seconds to a minute). A ``collided_table`` grasp has no recording
  at all (no physics ran): its table precheck is replayed kinematically instead.
- Proposals (grasp_id -1) and tuned grasps have no stored trial: "Simulate this grasp" runs
  ``ddg.sim.simulate`` in a background thread; the Tune panel calls :meth:`show_trial`.
"""

from __future__ import annotations

import contextlib
import html
import threading
import time

import numpy as np

from ddg.errors import DdgError
from ddg.sim import (
    OUTCOME_TEXT,
    PHASES,
    cause_moment,
    explain_cause,
    finger_contacts,
    frame_finger_table,
    object_lift,
    phase_spans,
    precheck_sweep,
    table_contacts,
    timeline_label,
    wrist_lift,
)
from ddg.sim._timeline import OTHER, finger_of_links
from ddg_viz._hands import HandRig, hand
from ddg_viz._render import NO_SHADOWS
from ddg_viz.panels._base import Panel

SPEEDS = {"0.1×": 0.1, "0.25×": 0.25, "0.5×": 0.5, "1× (real time)": 1.0, "2×": 2.0}
"""Playback speed labels → simulated seconds per wall-clock second."""
DEFAULT_SPEED = "0.25×"
HAND_OPACITY = 0.35
"""Default opacity of the replay hand (0 invisible … 1 opaque)."""
ARROW_M_PER_N = 0.002
"""Contact arrow length per newton, m/N (1 cm per 5 N)."""
ARROW_CAP_M = 0.08
"""Longest contact arrow, m (40 N at the scale above; stronger forces show by colour)."""
FPS = 30.0
"""Playback updates per wall-clock second."""

FINGER_RGB = {
    "palm": (110, 110, 110),
    "thumb": (31, 119, 180),
    "fore": (255, 127, 14),
    "middle": (44, 160, 44),
    "ring": (148, 103, 189),
    "little": (140, 86, 75),
    OTHER: (23, 190, 207),
}
"""Finger identity colours (dots at contact arrow tails, plot lines, the contact table)."""
TABLE_RGB = (214, 39, 40)
"""Hand–table contacts."""
PHASE_RGB = ((158, 202, 225), (253, 208, 162), (199, 233, 192), (218, 218, 235))
"""Phase strip colours: approach, close, lift, hold."""
FORCE_RAMP = np.array([[40, 60, 190], [120, 40, 180], [200, 40, 120], [235, 90, 20]], np.float64)
"""Force colour ramp, low → high: blue, purple, magenta, orange (all dark enough on white)."""


def force_rgb(force: np.ndarray, hi: float) -> np.ndarray:
    """(N,) forces → (N, 3) uint8 on :data:`FORCE_RAMP` over [0, hi] N."""
    u = np.clip(np.asarray(force, np.float64) / max(hi, 1e-9), 0.0, 1.0) * (len(FORCE_RAMP) - 1)
    i = np.minimum(u.astype(int), len(FORCE_RAMP) - 2)
    f = (u - i)[:, None]
    return (FORCE_RAMP[i] * (1 - f) + FORCE_RAMP[i + 1] * f).astype(np.uint8)


def _css(rgb) -> str:
    return f"rgb({int(rgb[0])},{int(rgb[1])},{int(rgb[2])})"


def _nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 5 × 10^k at or above x (at least 1)."""
    x = max(float(x), 1.0)
    e = 10 ** np.floor(np.log10(x))
    return float(next(m * e for m in (1, 2, 5, 10) if m * e >= x - 1e-9))


def _with_now(x: np.ndarray, ys: list[np.ndarray], k: int, t: float, lo: float, hi: float):
    """Plot data with a vertical "now" line at time t: two rows at x = t inserted after frame k
    (the series keep frame k's values there, so no line breaks) and a last series that is NaN
    except lo, hi on those rows."""
    at = k + 1
    xs = np.insert(np.asarray(x, np.float64), at, [t, t])
    out = [xs]
    for y in ys:
        y = np.asarray(y, np.float64)
        out.append(np.insert(y, at, [y[k], y[k]]))
    now = np.full(len(xs), np.nan)
    now[at], now[at + 1] = lo, hi
    out.append(now)
    return tuple(out)


_NOW = {"label": "now", "stroke": "#222", "width": 1.5, "dash": (4, 3), "points": {"show": False}}


PLOT_EVERY = 0.25
"""Seconds between updates of the plots' "now" line while playing (a plot update re-sends
its data; per tick, eight pages at once could not keep up)."""


class ReplayPanel(Panel):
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
        self, recording, title: str, outcome: str | None, cause: str | None, waypoints=None
    ) -> None:
        """Replay a trial: ``recording`` (a TrialRecording) under ``title`` with its outcome and
        cause (the Tune panel shows a tuned grasp's trial here). A collided trial has no
        recording: pass its ``waypoints`` (W, 7 + D) to replay its table precheck instead."""
        if recording is None or recording.n_frames == 0:
            if outcome == "collided" and waypoints is not None:
                self._token += 1
                self._show_empty(f"**{title}** · {self._outcome_words(outcome, cause)}")
                self._precheck_bg(np.asarray(waypoints), title, outcome, cause)
                return
            raise DdgError(f"{title}: the trial has no recording to replay (outcome {outcome})")
        self._set_trial(recording, title, outcome, cause, table=None, kinematic=False)
        self._table_bg()

    def _set_trial(self, rec, title, outcome, cause, table, kinematic) -> None:
        self.pause()
        self._token += 1
        h = hand(self.s.app.hand_name)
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
                self.s.app.hand_name,
                opacity=float(self.gui_opacity.value),
            )
        self.rig.set_visible(bool(self.gui_hand.value))
        mesh = self.s.bundle.object_mesh_local if self.s.bundle is not None else None
        if self.object_frame is not None and self._object_scene is self.s.bundle:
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
            self._object_scene = self.s.bundle

    # -- background work ---------------------------------------------------------------------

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

    # -- drawing -----------------------------------------------------------------------------

    def show_frame(self, k: int) -> None:
        """Show recorded frame ``k`` (clamped to the recording)."""
        rec = self.recording
        if rec is None:
            raise DdgError("no recording loaded: select a grasp with a stored trial")
        k = int(np.clip(k, 0, rec.n_frames - 1))
        self._show(k, float(rec.time[k]))

    def _show(self, k: int, t: float) -> None:
        rec = self.recording
        self.frame, self.time = k, t
        wrist, joints, obj = rec.pose_at(t)
        with self._draw_lock, self.s.api.atomic():
            self.rig.pose(np.concatenate([wrist, joints]))
            if self.object_frame is not None:
                self.object_frame.position = obj[:3]
                self.object_frame.wxyz = obj[3:]
            now = time.perf_counter()
            fresh = k != getattr(self, "_panel_k", None) or not self.playing
            if fresh:  # the 3D moves every tick; the panel follows recorded frames only
                self._panel_k = k
                self._draw_contacts(k)
                self.gui_time.content = f"**{timeline_label(rec, k)}**"
                self.gui_strip.content = self._strip_html(t)
                self._finger_table(k)
                with self.quiet():
                    self.gui_frame.value = k
            if fresh and (not self.playing or now - getattr(self, "_plot_at", 0.0) > PLOT_EVERY):
                self._plot_at = now  # three plots re-sent per frame flooded 8 pages at once
                self._plots()
        self.updates += 1

    def _redraw(self) -> None:
        if self.recording is not None:
            with self._draw_lock, self.s.api.atomic():
                self._draw_contacts(self.frame)

    def _clear_contacts(self) -> None:
        for node in self._nodes.values():
            node.remove()
        self._nodes = {}

    def _draw_contacts(self, k: int) -> None:
        self._clear_contacts()
        rec, h = self.recording, hand(self.s.app.hand_name)
        ct = rec.contacts(k)
        if self.gui_contacts.value and len(ct["force"]):
            f = np.asarray(ct["force"], np.float64)
            n = np.asarray(ct["normal"], np.float64)
            tip = np.asarray(ct["pos"], np.float64)
            length = np.minimum(f * ARROW_M_PER_N, ARROW_CAP_M)[:, None]
            tail = tip - n * np.maximum(length, 0.004)
            self._nodes["arrows"] = self.scene.add_arrows(
                "/replay/contacts/arrows",
                np.stack([tail, tip], axis=1).astype(np.float32),
                force_rgb(f, self.force_hi),
                shaft_radius=0.0012,
                head_radius=0.0028,
                head_length=0.005,
            )
            fingers = finger_of_links(h, ct["link"])
            self._nodes["bases"] = self.scene.add_point_cloud(
                "/replay/contacts/bases",
                tail.astype(np.float32),
                np.array([FINGER_RGB[x] for x in fingers], np.uint8),
                point_size=0.005,
                point_shape="circle",
                precision="float32",
            )
            if self.gui_labels.value:
                for fg in dict.fromkeys(fingers):
                    sel = np.flatnonzero(fingers == fg)
                    j = sel[int(np.argmax(f[sel]))]
                    self._nodes[f"label/{fg}"] = self.scene.add_label(
                        f"/replay/contacts/label_{fg}",
                        f"{fg} {f[sel].sum():.1f} N",
                        position=tuple(tail[j]),
                        font_screen_scale=0.7,
                    )
        tab = self.table
        if self.gui_table.value and tab is not None and k < tab.n_frames:
            tc = tab.frame(k)
            if len(tc["depth"]):
                self._nodes["table"] = self.scene.add_point_cloud(
                    "/replay/contacts/table",
                    tc["pos"].astype(np.float32),
                    TABLE_RGB,
                    point_size=0.008,
                    point_shape="diamond",
                    precision="float32",
                )
                links = sorted({h.links[v] for v in tc["link"] if 0 <= v < len(h.links)})
                self._nodes["table_label"] = self.scene.add_label(
                    "/replay/contacts/table_label",
                    "table touch: " + ", ".join(links or ["hand"]),
                    position=tuple(tc["pos"][0]),
                    font_screen_scale=0.7,
                )

    def _strip_html(self, t: float) -> str:
        """The phase strip: one block per phase (width ∝ duration), the current time as a black
        line, the cause moment as a red mark."""
        rec = self.recording
        t_end = max(float(rec.time[-1]), 1e-9)
        blocks = []
        for sp in phase_spans(rec):
            w = 100.0 * max(sp.t1 - sp.t0, 0.0) / t_end if rec.n_frames > 1 else 100.0
            blocks.append(
                f'<div title="{sp.name}: {sp.t0:.2f}–{sp.t1:.2f} s" style="width:{w:.2f}%;'
                f"background:{_css(PHASE_RGB[sp.index])};overflow:hidden;white-space:nowrap;"
                f'text-align:center">{sp.name} {sp.t1 - sp.t0:.2f}s</div>'
            )
        marks = f'<div style="position:absolute;top:-2px;bottom:-2px;left:{100 * t / t_end:.2f}%;'
        marks += 'width:2px;background:#111"></div>'
        if self.moment is not None:
            x = 100 * self.moment.time / t_end
            marks += (
                f'<div title="{html.escape(self.cause or "")}" style="position:absolute;'
                f"top:-2px;bottom:-2px;left:calc({x:.2f}% - 1px);width:3px;"
                f'background:{_css(TABLE_RGB)}"></div>'
            )
        missing = [p for p in PHASES if p not in {sp.name for sp in phase_spans(rec)}]
        note = f" · not reached: {', '.join(missing)}" if missing else ""
        cause = " · <span style='color:#d62728'>▮</span> cause" if self.moment else ""
        return (
            '<div style="font-size:11px;line-height:16px">'
            '<div style="position:relative;display:flex;height:16px;border:1px solid #999;'
            f'border-radius:2px">{"".join(blocks)}{marks}</div>'
            f"<div>0 s … {t_end:.2f} s · ▮ now{cause}{note}</div></div>"
        )

    def _finger_table(self, k: int) -> None:
        rows = frame_finger_table(self.recording, k, hand(self.s.app.hand_name))
        if not rows:
            self.gui_fingers.content = (
                '<div style="font-size:12px">No finger touches the object at this frame.</div>'
            )
            return
        cells = "".join(
            "<tr>"
            f'<td><span style="display:inline-block;width:9px;height:9px;border-radius:50%;'
            f'background:{_css(FINGER_RGB[r["finger"]])}"></span> {r["finger"]}</td>'
            f"<td>{html.escape(', '.join(x.split('_')[-1] for x in r['links']))}</td>"
            f'<td style="text-align:right">{r["contacts"]}</td>'
            f'<td style="text-align:right">{r["force"]:.1f}</td>'
            f'<td style="text-align:right">{r["max"]:.1f}</td></tr>'
            for r in rows
        )
        self.gui_fingers.content = (
            '<table style="font-size:12px;width:100%;border-collapse:collapse">'
            "<tr style='border-bottom:1px solid #ccc'><th align=left>finger</th>"
            "<th align=left>links</th><th>contacts</th><th>force N</th><th>max N</th></tr>"
            f"{cells}</table>"
        )

    def _legend(self) -> None:
        hi = self.force_hi
        stops = ", ".join(
            f"{_css(c)} {100 * i / (len(FORCE_RAMP) - 1):.0f}%" for i, c in enumerate(FORCE_RAMP)
        )
        fingers = "".join(
            f'<span style="display:inline-flex;align-items:center;gap:3px;margin-right:7px">'
            f'<span style="width:9px;height:9px;border-radius:50%;background:{_css(rgb)}"></span>'
            f"{name}</span>"
            for name, rgb in FINGER_RGB.items()
            if name != OTHER
        )
        self.gui_legend.content = (
            '<div style="font-size:11px;line-height:15px">'
            "<div>Contact arrow colour: normal force (N)</div>"
            f'<div style="height:10px;border-radius:2px;background:linear-gradient(to right, '
            f'{stops})"></div><div style="display:flex;justify-content:space-between">'
            f"<span>0</span><span>{hi / 2:g}</span><span>{hi:g} N</span></div>"
            f"<div>Arrow length: 1 cm per {0.01 / ARROW_M_PER_N:g} N (at most "
            f"{100 * ARROW_CAP_M:g} cm), tip at the contact, pointing into the object.</div>"
            f"<div>Dot at the arrow's tail = finger: {fingers}</div>"
            f'<div><span style="color:{_css(TABLE_RGB)}">◆</span> hand–table contact</div>'
            "</div>"
        )

    def _plot_setup(self) -> None:
        """Series, axes and the data of the three plots for the current trial (per trial; a
        frame change only moves the "now" line, :meth:`_plots`)."""
        rec, fc = self.recording, self.fingers
        colors = [_css(FINGER_RGB[f]) for f in fc.fingers]
        plots = {}
        # force per finger
        hi = max(float(fc.force.max(initial=0.0)), 1.0)
        self.gui_plot_force.series = (
            {"label": "t (s)"},
            *(
                {"label": f, "stroke": c, "width": 1.8, "points": {"show": False}}
                for f, c in zip(fc.fingers, colors, strict=True)
            ),
            _NOW,
        )
        self.gui_plot_force.scales = {"x": {"time": False}, "y": {"range": [0, hi]}}
        plots["force"] = (self.gui_plot_force, list(fc.force.T), 0.0, hi)
        # heights
        z, zw = object_lift(rec), wrist_lift(rec)
        lo = min(float(z.min()), float(zw.min()), 0.0)
        top = max(float(z.max()), float(zw.max()), 0.05)
        self.gui_plot_height.series = (
            {"label": "t (s)"},
            {"label": "object", "stroke": "#1f77b4", "width": 2, "points": {"show": False}},
            {
                "label": "wrist (0 = where closing ended)",
                "stroke": "#999",
                "width": 1.5,
                "dash": (6, 3),
                "points": {"show": False},
            },
            _NOW,
        )
        self.gui_plot_height.scales = {"x": {"time": False}, "y": {"range": [lo, top]}}
        plots["height"] = (self.gui_plot_height, [z, zw], lo, top)
        # who touches what: one row per finger (and the table), drawn where in contact
        rows = list(fc.fingers)
        ys = [np.where(fc.touching[:, j], j + 1.0, np.nan) for j in range(len(rows))]
        series = [
            {"label": f, "stroke": c, "width": 6, "points": {"show": False}}
            for f, c in zip(rows, colors, strict=True)
        ]
        if self.table is not None and self.table.n_frames == rec.n_frames:
            rows.append("table")
            ys.append(np.where(self.table.touching, len(rows) * 1.0, np.nan))
            series.append(
                {
                    "label": "table",
                    "stroke": _css(TABLE_RGB),
                    "width": 6,
                    "points": {"show": True, "size": 5},
                }
            )
        self.gui_plot_touch.series = ({"label": "t (s)"}, *series, _NOW)
        self.gui_plot_touch.scales = {"x": {"time": False}, "y": {"range": [0.5, len(rows) + 0.5]}}
        self.gui_plot_touch.axes = (
            {},
            {
                "splits": tuple(float(j + 1) for j in range(len(rows))),
                "values": tuple(rows),
                "size": 58,
            },
        )
        plots["touch"] = (self.gui_plot_touch, ys, 0.5, len(rows) + 0.5)
        self._plot_data = plots

    def _plots(self) -> None:
        """The plots' data with the "now" line at the shown time."""
        rec = self.recording
        if rec is None or not self._plot_data:
            return
        t = np.asarray(rec.time, np.float64)
        for handle, ys, lo, hi in self._plot_data.values():
            handle.data = _with_now(t, ys, self.frame, self.time, lo, hi)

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

    def close(self) -> None:
        self._token += 1
        self.pause()


__all__ = ["DEFAULT_SPEED", "PHASES", "SPEEDS", "ReplayPanel", "force_rgb"]
