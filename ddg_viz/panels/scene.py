"""Scene: facts, the view picker (proposing view I0 and each EM-paired view named), the view's
cloud and frustum, the object mesh (off by default), and the view's depth and EM input images.

Only the shown view's frustum is drawn by default: twenty frustums filled half the view and
hid the object. The other views' frustums are one checkbox away.
"""

from __future__ import annotations

import numpy as np

from ddg.geometry import matrix_to_quat
from ddg_viz._colors import channels_rgb, depth_rgb
from ddg_viz._layout import CLOUD_COLOURS
from ddg_viz._render import NO_SHADOWS
from ddg_viz.panels._base import Panel

PROPOSING_VIEW = 0
"""The view GM1 proposed every stored grasp from (I0, ``ddg.data`` generation step 2)."""
SHOWN = (230, 80, 30)
OTHER = (90, 90, 90)


def view_label(view_id: int, n_paired: int) -> str:
    """A View dropdown entry: the id first (parsed back), then what the view is for."""
    role = ["I0, proposing"] if view_id == PROPOSING_VIEW else []
    if n_paired:
        role.append(f"EM view of {n_paired} grasp{'s' if n_paired != 1 else ''}")
    return f"{view_id} · {', '.join(role)}" if role else str(view_id)


class ScenePanel(Panel):
    key, title, tab = "scene", "Scene", "Scene"

    def build(self) -> None:
        lay = self.s.layout
        self.gui_info = self.gui.add_markdown("*No scene open.*")
        self.gui_view = self.gui.add_dropdown(
            "View",
            ("(none)",),
            hint="the camera whose partial cloud is shown; GM1 proposed from view 0 (I0), "
            "each grasp is scored by the EM on the view it is paired with",
        )
        self.gui_colour = self.gui.add_dropdown(
            "Cloud colour", CLOUD_COLOURS, initial_value=lay.cloud_colour
        )
        self.gui_cloud = self.gui.add_checkbox("Cloud", lay.layers["cloud"])
        self.gui_mesh = self.gui.add_checkbox("Object mesh", lay.layers["object_mesh"])
        self.gui_frustums = self.gui.add_checkbox("View frustum", lay.layers["frustums"])
        self.gui_all_frustums = self.gui.add_checkbox("All views' frustums", False)
        with self.gui.add_folder("View images", expand_by_default=False):
            blank = np.zeros((32, 32, 3), np.uint8)
            self.gui_depth = self.gui.add_image(blank, label="depth (DDG crop, near = bright)")
            self.gui_em_image = self.gui.add_image(
                blank, label="EM input (R distance, G mean curvature, B Gaussian curvature)"
            )
        self.nodes: dict[str, object] = {}
        self.shown = True

        @self.gui_view.on_update
        def _(_event) -> None:
            head = self.gui_view.value.split(" ")[0]
            if not self._quiet and head.isdigit():
                self.s.guard("View", self.s.select_view, int(head))

        @self.gui_colour.on_update
        def _(_event) -> None:
            if not self._quiet:
                self.s.guard("Cloud colour", self.draw_cloud)

        self.gui_cloud.on_update(lambda _e: self._visible("cloud", self.gui_cloud.value))
        self.gui_mesh.on_update(lambda _e: self._visible("mesh", self.gui_mesh.value))
        for box in (self.gui_frustums, self.gui_all_frustums):
            box.on_update(lambda _e: self.style_frustums())

    def _visible(self, node: str, visible: bool) -> None:
        h = self.nodes.get(node)
        if h is not None:
            h.visible = visible and self.shown

    def set_visible(self, visible: bool) -> None:
        """Show this panel's layers as their checkboxes say, or hide them all but the table
        (the Compare workspace draws its own copies); redraws keep to it."""
        self.shown = visible
        self._visible("cloud", self.gui_cloud.value)
        self._visible("mesh", self.gui_mesh.value)
        self.style_frustums()

    def view_options(self) -> list[str]:
        b, c = self.s.bundle, self.s.candidates
        counts: dict[int, int] = {}
        if c is not None and c.source == "store":
            ids, n = np.unique(np.asarray(c.view_id), return_counts=True)
            counts = {int(i): int(k) for i, k in zip(ids, n, strict=True)}
        return [view_label(v, counts.get(v, 0)) for v in b.view_ids] or ["(none)"]

    def on_scene(self) -> None:
        b = self.s.bundle
        r = b.row
        c = b.candidates
        succ = sum(o == "success" for o in c.outcome)
        self.gui_info.content = (
            "| | |\n|---|---|\n"
            f"| scene | `{b.scene_id}` |\n"
            f"| object | {r['object_id']} ({r['class']}, {r['split']}) |\n"
            f"| scale / mass / friction | {r['scale']:.2f} / {r['mass']:.3f} kg"
            f" / {r['friction']:.2f} |\n"
            f"| views | {len(b.views)} |\n"
            f"| stored grasps | {len(c)} by {r['gm']} from view {PROPOSING_VIEW} (I0), "
            f"{succ} success |"
        )
        for h in self.nodes.values():
            h.remove()
        self.nodes.clear()
        self.nodes["table"] = self.scene.add_grid(
            "/scene/table",
            width=1.0,
            height=1.0,
            cell_size=0.05,
            position=(0, 0, -0.0005),
            shadow_opacity=0.0,
        )
        mesh = b.object_mesh
        if mesh is not None:
            self.nodes["mesh"] = self.scene.add_mesh_simple(
                "/scene/object",
                mesh.vertices.astype(np.float32),
                mesh.faces.astype(np.uint32),
                color=(180, 180, 200),
                opacity=0.6,
                visible=self.gui_mesh.value and self.shown,
                **NO_SHADOWS,
            )
        for v in b.views:
            k = v.intrinsics
            T = v.T_world_cam
            self.nodes[f"frustums/{v.view_id}"] = self.scene.add_camera_frustum(
                f"/scene/frustums/{v.view_id}",
                fov=2 * np.arctan2(k.height / 2, k.fy),
                aspect=k.width / k.height,
                scale=0.04,
                color=OTHER,
                wxyz=matrix_to_quat(T[:3, :3]),
                position=T[:3, 3],
                visible=False,
                thickness=0.001,
                **NO_SHADOWS,
            )
        self.on_view()

    def on_rank(self) -> None:
        if self.s.bundle is not None:  # a live proposal changes which views are paired
            self._view_options()

    def _view_options(self) -> None:
        with self.quiet():
            opts = self.view_options()
            self.gui_view.options = opts
            match = [o for o in opts if o.split(" ")[0] == str(self.s.view_id)]
            self.gui_view.value = match[0] if match else opts[0]

    def on_view(self) -> None:
        if self.s.bundle is None:
            return
        self._view_options()
        self.draw_cloud()
        self.style_frustums()
        self.draw_images()

    def style_frustums(self) -> None:
        vid = self.s.view_id
        for name, h in self.nodes.items():
            if not name.startswith("frustums/"):
                continue
            shown = int(name.split("/")[1]) == vid
            h.color = SHOWN if shown else OTHER
            h.visible = self.shown and (
                (shown and self.gui_frustums.value) or (not shown and self.gui_all_frustums.value)
            )

    def draw_cloud(self) -> None:
        b, vid = self.s.bundle, self.s.view_id
        if b is None or vid is None:
            return
        pts = b.cloud(vid)
        colours = b.cloud_colours(vid, self.gui_colour.value)
        with self.s.api.atomic():
            self.nodes["cloud"] = self.scene.add_point_cloud(
                "/scene/cloud",
                pts,
                colours,
                point_size=0.003,
                point_shape="circle",
                visible=self.gui_cloud.value and self.shown,
            )

    def draw_images(self) -> None:
        """The shown view's stored depth crop and the EM input computed from it."""
        b, vid = self.s.bundle, self.s.view_id
        from ddg.sensing import ddg_depth_from_png

        png = b.depth_image(vid)
        self.gui_depth.image = depth_rgb(ddg_depth_from_png(png, b.view(vid).intrinsics))
        self.gui_em_image.image = channels_rgb(b.em_image(vid))
