"""Drawing a replayed trial: the hand and object at the shown time, contact arrows with finger
dots and labels, hand–table contacts, the phase strip, the per-finger table, the legend and the
three plots with their "now" line. :class:`ReplayDrawing` is part of
:class:`~ddg_viz.panels.replay.ReplayPanel`, which owns the handles and the loaded trial.

Design choices:

- Contact arrows end at the contact point and point into the object along the contact normal:
  colour = normal force on :data:`FORCE_RAMP` from 0 to the trial's largest force (colour bar
  in newtons), length = :data:`ARROW_M_PER_N` per newton, capped at :data:`ARROW_CAP_M`; the dot
  at an arrow's tail has its finger's colour (:data:`FINGER_RGB`).
- While playing, the 3D moves every tick; the panel (time, strip, finger table) follows the
  recorded frames only, and the plots' "now" line moves every :data:`PLOT_EVERY` seconds.
"""

from __future__ import annotations

import html
import time

import numpy as np

from ddg.errors import DdgError
from ddg.sim import PHASES, frame_finger_table, object_lift, phase_spans, timeline_label, wrist_lift
from ddg.sim._contacts import OTHER, finger_of_links
from ddg_viz._hands import hand

ARROW_M_PER_N = 0.002
"""Contact arrow length per newton, m/N (1 cm per 5 N)."""
ARROW_CAP_M = 0.08
"""Longest contact arrow, m (40 N at the scale above; stronger forces show by colour)."""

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


class ReplayDrawing:
    """The Replay panel's drawing: one frame of the loaded trial in 3D and in the panel."""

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
        rec, h = self.recording, hand(self.rig_hand)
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
        rows = frame_finger_table(self.recording, k, hand(self.rig_hand))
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
