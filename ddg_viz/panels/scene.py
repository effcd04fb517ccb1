"""Scene: facts table, object mesh (off by default), the view's cloud, view frustums and picker."""

from __future__ import annotations

import numpy as np

from ddg.geometry import matrix_to_quat
from ddg_viz._layout import CLOUD_COLOURS
from ddg_viz.panels._base import Panel


class ScenePanel(Panel):
    key, title, tab = "scene", "Scene", "Scene"

    def build(self) -> None:
        lay = self.s.layout
        self.gui_info = self.gui.add_markdown("*No scene open.*")
        self.gui_view = self.gui.add_dropdown("View", ("(none)",))
        self.gui_colour = self.gui.add_dropdown(
            "Cloud colour", CLOUD_COLOURS, initial_value=lay.cloud_colour
        )
        self.gui_cloud = self.gui.add_checkbox("Cloud", lay.layers["cloud"])
        self.gui_mesh = self.gui.add_checkbox("Object mesh", lay.layers["object_mesh"])
        self.gui_frustums = self.gui.add_checkbox("Frustums", lay.layers["frustums"])
        self.nodes: dict[str, object] = {}

        @self.gui_view.on_update
        def _(_event) -> None:
            if not self._quiet and self.gui_view.value.isdigit():
                self.s.guard("View", self.s.select_view, int(self.gui_view.value))

        @self.gui_colour.on_update
        def _(_event) -> None:
            if not self._quiet:
                self.s.guard("Cloud colour", self.draw_cloud)

        for box, node in (
            (self.gui_cloud, "cloud"),
            (self.gui_mesh, "mesh"),
            (self.gui_frustums, "frustums"),
        ):
            box.on_update(lambda _e, b=box, n=node: self._toggle(n, b.value))

    def _toggle(self, node: str, visible: bool) -> None:
        for name, h in self.nodes.items():
            if name == node or name.startswith(node + "/"):
                h.visible = visible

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
            f"| GM | {r['gm']} |\n| views / grasps | {len(b.views)} / {len(c)} ({succ} success) |"
        )
        with self.quiet():
            opts = [str(v) for v in b.view_ids] or ["(none)"]
            self.gui_view.options = opts
            self.gui_view.value = str(self.s.view_id) if self.s.view_id is not None else opts[0]
        for h in self.nodes.values():
            h.remove()
        self.nodes.clear()
        self.scene.add_grid(
            "/table", width=1.0, height=1.0, cell_size=0.05, position=(0, 0, -0.0005)
        )
        mesh = b.object_mesh
        if mesh is not None:
            self.nodes["mesh"] = self.scene.add_mesh_simple(
                "/scene/object",
                mesh.vertices.astype(np.float32),
                mesh.faces.astype(np.uint32),
                color=(180, 180, 200),
                opacity=0.6,
                visible=self.gui_mesh.value,
            )
        for v in b.views:
            k = v.intrinsics
            T = v.T_world_cam
            self.nodes[f"frustums/{v.view_id}"] = self.scene.add_camera_frustum(
                f"/scene/frustums/{v.view_id}",
                fov=2 * np.arctan2(k.height / 2, k.fy),
                aspect=k.width / k.height,
                scale=0.05,
                color=(30, 30, 30),
                wxyz=matrix_to_quat(T[:3, :3]),
                position=T[:3, 3],
                visible=self.gui_frustums.value,
                thickness=0.0015,
            )
        self.draw_cloud()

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
                visible=self.gui_cloud.value,
            )
            for v in b.view_ids:  # the selected view's frustum stands out
                h = self.nodes.get(f"frustums/{v}")
                if h is not None:
                    h.color = (230, 80, 30) if v == vid else (30, 30, 30)
