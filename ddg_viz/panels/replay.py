"""Replay: the stored trial of the selected grasp (hand, object, contact forces) on a timeline,
and a live "Re-simulate" that says whether the simulator still agrees with the store."""

from __future__ import annotations

import threading
import time

import numpy as np

from ddg.errors import DdgError
from ddg.sim import PHASES
from ddg_viz._hands import HandRig
from ddg_viz.panels._base import Panel

SPEEDS = ("0.25", "0.5", "1", "2", "4")
FORCE_SCALE = 0.02
"""Arrow length per newton of contact force, m/N."""


class ReplayPanel(Panel):
    key, title, tab = "replay", "Replay", "Replay"

    def build(self) -> None:
        self.gui_info = self.gui.add_markdown("*Select a grasp to replay its trial.*")
        self.gui_frame = self.gui.add_slider("Frame", 0, 1, 1, 0, disabled=True)
        self.gui_play = self.gui.add_button("Play / pause", disabled=True)
        self.gui_step = self.gui.add_button_group("Step", ("◀", "▶"))
        self.gui_speed = self.gui.add_dropdown("Speed", SPEEDS, initial_value="1")
        self.gui_contacts = self.gui.add_checkbox("Contacts", self.layer("contacts"))
        self.gui_resim = self.gui.add_button("Re-simulate", disabled=True)
        self.gui_resim_info = self.gui.add_markdown("")
        self.recording = None
        self.grasp = None
        self.frame = 0
        self.playing = False
        self.updates = 0
        self.rig: HandRig | None = None
        self.object_frame = None
        self.arrows = None
        self.resim = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

        @self.gui_frame.on_update
        def _(_e) -> None:
            if not self._quiet:
                self.s.guard("Replay", self.show_frame, int(self.gui_frame.value))

        self.gui_play.on_click(lambda _e: self.s.guard("Play", self.toggle))
        self.gui_step.on_click(
            lambda _e: self.s.guard("Step", self.step, 1 if self.gui_step.value == "▶" else -1)
        )
        self.gui_resim.on_click(
            lambda _e: threading.Thread(target=self._resim_bg, daemon=True).start()
        )

    # -- session hooks -----------------------------------------------------------------------

    def on_scene(self) -> None:
        self.pause()
        self.recording = None
        self.grasp = None
        if self.rig is not None:
            self.rig.set_visible(False)
        if self.object_frame is not None:
            self.object_frame.visible = False
        self.gui_info.content = "*Select a grasp to replay its trial.*"

    def on_select(self) -> None:
        self.s.guard("Replay", self.load, self.s.selected)

    # -- loading and drawing -----------------------------------------------------------------

    def load(self, i: int) -> None:
        """Load the stored recording of candidate ``i`` and show its first frame."""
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
        self.recording = rec
        outcome = c.outcome[i] or "unsimulated"
        cause = f" · cause **{c.cause[i]}**" if c.cause[i] else ""
        if rec is None or rec.n_frames == 0:
            self.gui_info.content = f"grasp {gid}: **{outcome}**{cause} · no stored recording"
            self.gui_frame.disabled = self.gui_play.disabled = True
            return
        span = f"{rec.n_frames} frames, {float(rec.time[-1]):.2f} s"
        self.gui_info.content = f"grasp {gid}: **{outcome}**{cause} · {span}"
        with self.quiet():
            self.gui_frame.max = rec.n_frames - 1
            self.gui_frame.value = 0
        self.gui_frame.disabled = self.gui_play.disabled = False
        self._ensure_nodes()
        self.show_frame(0)

    def _ensure_nodes(self) -> None:
        if self.rig is None:
            self.rig = HandRig(self.scene, "/replay/hand", self.s.app.hand_name)
        self.rig.set_visible(self.layer("replay"))
        mesh = self.s.bundle.object_mesh_local
        if mesh is not None:
            self.object_frame = self.scene.add_frame("/replay/object", show_axes=False)
            self.scene.add_mesh_simple(
                "/replay/object/mesh",
                mesh.vertices.astype(np.float32),
                mesh.faces.astype(np.uint32),
                color=(120, 140, 200),
            )

    def show_frame(self, k: int) -> None:
        rec = self.recording
        if rec is None:
            raise DdgError("no recording loaded: select a grasp with a stored trial")
        k = int(np.clip(k, 0, rec.n_frames - 1))
        self.frame = k
        wp = np.concatenate([rec.wrist[k], rec.joints[k]]).astype(np.float64)
        with self.s.api.atomic():
            self.rig.pose(wp)
            if self.object_frame is not None:
                self.object_frame.position = rec.object_pose[k, :3]
                self.object_frame.wxyz = rec.object_pose[k, 3:]
            self._draw_contacts(k)
            with self.quiet():
                self.gui_frame.value = k
        self.updates += 1

    def _draw_contacts(self, k: int) -> None:
        ct = self.recording.contacts(k)
        if self.arrows is not None:
            self.arrows.remove()
            self.arrows = None
        if not self.gui_contacts.value or not len(ct["force"]):
            return
        tips = ct["pos"] + ct["normal"] * (ct["force"][:, None] * FORCE_SCALE)
        self.arrows = self.scene.add_arrows(
            "/replay/contacts",
            np.stack([ct["pos"], tips], axis=1).astype(np.float32),
            (250, 200, 40),
            shaft_radius=0.0015,
            head_radius=0.004,
            head_length=0.006,
        )

    # -- playback ----------------------------------------------------------------------------

    def step(self, d: int) -> None:
        self.pause()
        self.show_frame(self.frame + d)

    def toggle(self) -> None:
        self.pause() if self.playing else self.play()

    def play(self) -> None:
        if self.recording is None:
            raise DdgError("no recording loaded: select a grasp with a stored trial")
        if self.frame >= self.recording.n_frames - 1:
            self.frame = 0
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
        last = time.perf_counter()
        while not self._stop.wait(1 / 30):  # ≈ 30 updates/s, in simulated time × speed
            now = time.perf_counter()
            t += (now - last) * float(self.gui_speed.value)
            last = now
            k = rec.frame_at(t)
            self.s.guard("Replay", self.show_frame, k)
            if k >= rec.n_frames - 1:
                break
        self.playing = False

    # -- live re-simulation ------------------------------------------------------------------

    def resimulate(self) -> dict:
        """Run the selected grasp's trial again; compare with the stored outcome."""
        from ddg.sim import simulate

        i = self.grasp
        if i is None:
            raise DdgError("select a grasp first")
        c = self.s.candidates
        res = simulate(self.s.bundle.scene, c.waypoints[i], grasp_type=int(c.grasp_type[i]))
        stored = c.outcome[i]
        agree = stored is None or res.outcome == stored
        self.resim = {"outcome": res.outcome, "cause": res.cause, "stored": stored, "agree": agree}
        self.gui_resim_info.content = (
            f"re-simulated: **{res.outcome}**"
            + (f" ({res.cause})" if res.cause else "")
            + f" · stored: {stored or '—'} · "
            + ("agrees ✓" if agree else "**disagrees ✗**")
        )
        if res.recording is not None and res.recording.n_frames:
            self.recording = res.recording
            self.frame = 0
            with self.quiet():
                self.gui_frame.max = res.recording.n_frames - 1
            self._ensure_nodes()
            self.show_frame(0)
        return self.resim

    def _resim_bg(self) -> None:
        note = self.s.api.add_notification("Re-simulate", "running the trial…", loading=True)
        try:
            self.s.guard("Re-simulate", self.resimulate)
        finally:
            if note is not None:
                note.remove()

    def close(self) -> None:
        self.pause()


__all__ = ["PHASES", "ReplayPanel"]
