"""Why the EM scores a candidate so: the gradient of its success probability w.r.t. the wrist
pose (arrows at the wrist: green the translation that raises the score, orange the rotation
axis, right-hand rule) and each joint (bars), and an occlusion map of the view it reads (which
parts of the object the estimate rests on). The computations are ``ddg.em.grasp_saliency`` and
``ddg.em.occlusion_map``; this panel draws them for the selected candidate (else the top one).
"""

from __future__ import annotations

import threading

import numpy as np

from ddg.em import grasp_saliency, occlusion_map, to_camera_frame
from ddg.errors import DdgError
from ddg.record._style import diverging_rgb
from ddg_viz._colors import channels_rgb
from ddg_viz._hands import hand
from ddg_viz.panels._base import Panel

STEP_T, STEP_R = 0.01, 0.1
"""The moves the read-out quotes: 1 cm of translation, 0.1 rad of rotation."""
BAR = 12
"""Characters of the longest joint bar."""


def joint_bars(names, grad: np.ndarray, k: int = 8) -> str:
    """Markdown bars of the ``k`` joints with the largest |∂p/∂q| (per 0.1 rad)."""
    order = np.argsort(-np.abs(grad))[:k]
    top = max(float(np.abs(grad[order[0]])), 1e-12) if len(order) else 1.0
    lines = ["| joint | Δp per +0.1 rad | |", "| --- | ---: | --- |"]
    for j in order:
        n = int(round(BAR * abs(grad[j]) / top))
        bar = ("▶" if grad[j] > 0 else "◀") * max(n, 1)
        lines.append(f"| {names[j]} | {grad[j] * STEP_R:+.4f} | {bar} |")
    return "\n".join(lines)


def _scale(m) -> float:
    return float(np.nanmax(np.abs(m.drop))) if np.isfinite(m.drop).any() else 1.0


def cloud_rgb(m, uv: np.ndarray, size: int = 224) -> np.ndarray:
    """A camera-space map as its cloud seen from the camera: each point (pixel ``uv``) in its
    cell's colour, the cloud's bounding box filling a ``size``² white image."""
    img = np.full((size, size, 3), 255, np.uint8)
    lo = np.array([m.u_edges[0], m.v_edges[0]])
    span = max(m.u_edges[-1] - m.u_edges[0], m.v_edges[-1] - m.v_edges[0], 1e-6)
    px = np.clip(((uv - lo) / span * (size - 1)).astype(int), 0, size - 1)
    rgb = diverging_rgb(m.point_values(), _scale(m))
    for du in (0, 1):  # 2-pixel dots
        for dv in (0, 1):
            img[np.minimum(px[:, 1] + dv, size - 1), np.minimum(px[:, 0] + du, size - 1)] = rgb
    return img


def occlusion_rgb(m, base_rgb: np.ndarray | None = None, size: int = 224) -> np.ndarray:
    """The map's cells as a ``size``² image, over ``base_rgb`` (the EM image) when given."""
    scale = _scale(m)
    rows, cols = m.drop.shape
    ri = np.minimum(np.arange(size) * rows // size, rows - 1)
    ci = np.minimum(np.arange(size) * cols // size, cols - 1)
    heat = diverging_rgb(m.drop[ri][:, ci], scale).astype(np.float64)
    if base_rgb is None:
        return heat.astype(np.uint8)
    return (0.55 * heat + 0.45 * base_rgb.astype(np.float64)).astype(np.uint8)


class WhyPanel(Panel):
    key, title, tab = "why", "Why this score", "Why"

    def build(self) -> None:
        self.gui.add_markdown(
            "For the selected candidate (else the top one) and the ranking EM: which way to "
            "move the hand to raise its score, and what of the view the score rests on."
        )
        self.gui_run = self.gui.add_button("Explain the candidate")
        self.gui_occlusion = self.gui.add_checkbox(
            "With occlusion map",
            True,
            hint="remove the object evidence one cell at a time and re-score (a few seconds)",
        )
        self.gui_arrows = self.gui.add_checkbox("Gradient arrows", True)
        self.gui_text = self.gui.add_markdown("")
        self.gui_bars = self.gui.add_markdown("")
        self.gui_image = self.gui.add_image(
            np.zeros((8, 8, 3), np.uint8), label="occlusion map", visible=False
        )
        self.nodes: dict = {}
        self.result: dict | None = None
        self._lock = threading.Lock()
        self.gui_run.on_click(lambda _e: self.s.guard("Explain", self.explain))
        self.gui_arrows.on_update(lambda _e: self._show_arrows())

    def _scorer(self):
        s = self.s
        scorer = s.app.scorer(s.ranking.scorer)
        if not scorer.tunable:
            loaded = [n for n in s.app.scorer_names() if s.app.scorer(n).tunable]
            raise DdgError(
                f"explaining needs an EM checkpoint as ranker, and the ranker is "
                f"{scorer.name!r}: pick one of {', '.join(loaded) or '(none loaded)'} above"
            )
        return scorer

    def explain(self) -> dict:
        """Compute and draw the selected (else top) candidate's saliency; returns the result."""
        s = self.s
        if s.candidates is None or s.bundle is None:
            raise DdgError("open a scene first")
        scorer = self._scorer()
        c, b = s.candidates, s.bundle
        i = int(s.top(1)[0]) if s.selected is None else int(s.selected)
        v = int(c.view_id[i])
        T = b.view(v).T_world_cam
        w_cam = to_camera_frame(c.waypoints[i], T)
        gtype, ranker = int(c.grasp_type[i]), scorer.ranker
        with self._lock:
            self.gui_text.content = "*computing the gradient …*"
            feats = scorer.features(b, v)
            sal = grasp_saliency(ranker.objective(feats), w_cam, gtype, ranker.config.n_types)
            occ = None
            if self.gui_occlusion.value:
                self.gui_text.content = "*computing the occlusion map …*"
                from ddg_viz._scorers import view_input

                occ = occlusion_map(ranker, view_input(ranker, b, v), w_cam, gtype)
        if s.bundle is not b:
            raise DdgError("another scene was opened meanwhile; the explanation was discarded")
        if s.view_id != v:  # show the view the EM read: its cloud is the one the map colours
            s.select_view(v)
        self.result = {"candidate": i, "view_id": v, "saliency": sal,
                       "world": sal.in_world(T), "occlusion": occ}  # fmt: skip
        self._draw(i, scorer.name)
        return self.result

    def _draw(self, i: int, name: str) -> None:
        r = self.result
        sal, world, occ = r["saliency"], r["world"], r["occlusion"]
        gt, gr = np.linalg.norm(sal.d_translation), np.linalg.norm(sal.d_rotation)
        self.gui_text.content = (
            f"**#{i}** · {name} p = **{sal.score:.3f}** (view {r['view_id']})  \n"
            f"best 1 cm move: Δp ≈ **{gt * STEP_T:+.4f}** (green arrow)  \n"
            f"best 0.1 rad turn: Δp ≈ **{gr * STEP_R:+.4f}** (orange, about its axis)"
        )
        self.gui_bars.content = joint_bars(hand(self.s.app.hand_name).joint_names, sal.d_joints)
        c = world.centre
        arrows, colours = [], []
        for g, col in ((world.d_translation, (40, 170, 60)), (world.d_rotation, (240, 140, 20))):
            n = float(np.linalg.norm(g))
            if n > 0:
                arrows.append([c, c + 0.08 * g / n])
                colours.append(col)
        with self.s.api.atomic():
            if arrows:
                self.nodes["arrows"] = self.scene.add_arrows(
                    "/why/arrows", np.array(arrows), np.array(colours, np.uint8),
                    shaft_radius=0.003, head_radius=0.008, head_length=0.015,
                    visible=self.gui_arrows.value,
                )  # fmt: skip
            elif "arrows" in self.nodes:
                self.nodes.pop("arrows").remove()
            self._draw_occlusion(occ, r["view_id"])

    def _draw_occlusion(self, occ, view_id: int) -> None:
        if occ is None:
            self.gui_image.visible = False
            if "cloud" in self.nodes:
                self.nodes.pop("cloud").remove()
            return
        b = self.s.bundle
        vals = occ.point_values()
        if vals is None:  # an image EM: the cells over its EM image
            self.gui_image.image = occlusion_rgb(occ, channels_rgb(b.em_image(view_id)))
        else:  # EM-G: the cloud from its camera, and in 3D, coloured by cell
            view, pts = b.view(view_id), b.cloud(view_id)
            T, k = view.T_world_cam, view.intrinsics
            p = (pts - T[:3, 3]) @ T[:3, :3]
            z = np.maximum(p[:, 2], 1e-6)
            uv = np.stack([k.fx * p[:, 0] / z + k.cx, k.fy * p[:, 1] / z + k.cy], 1)
            self.gui_image.image = cloud_rgb(occ, uv)
            self.nodes["cloud"] = self.scene.add_point_cloud(
                "/why/cloud", pts, diverging_rgb(vals, _scale(occ)),
                point_size=0.0045, point_shape="circle",
            )  # fmt: skip
        self.gui_image.visible = True
        self.gui_bars.content += (
            "\n\nOcclusion map: red cells hold evidence *for* success (removing them lowers "
            "p), blue *against*."
        )

    def _show_arrows(self) -> None:
        if "arrows" in self.nodes:
            self.nodes["arrows"].visible = self.gui_arrows.value

    def on_scene(self) -> None:
        self.clear()

    def on_select(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.result = None
        self.gui_text.content = ""
        self.gui_bars.content = ""
        self.gui_image.visible = False
        for node in self.nodes.values():
            node.remove()
        self.nodes.clear()
