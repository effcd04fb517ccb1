"""Teach: author a demonstration on an object (the open scene's, any library scene's, or a mesh
uploaded from the page: ``teach_object``), test it in simulation, save it, learn a grasp model
from the saved ones and propose with it (issue #17; beyond the paper).

The grasp is edited as one waypoint (wrist pose + joints) of the chosen hand (the store's, any
other built-in one such as Shadow, or a spec given with ``ddg-viz --hand-spec PATH``): a transform
gizmo at the wrist, the wrist's position and roll-pitch-yaw as numbers, a slider per joint (coupled
joints follow their leader), the hand's open and closed presets, and the whole waypoint as text (27
numbers for the built-in hand) to paste or copy. The read-out lists each link's signed distance to
the object (negative: penetration). *Test* runs the paper's trial of the grasp's approach
(``ddg.gm.demos.demo_waypoints``: a straight approach along the palm normal from the open pre-
shape) and replays it in the Replay tab; only a tested, successful grasp can be *Saved*, as a
demonstration file (``ddg.gm.demos.record_demonstration``) in ``<record dir>/demos/<hand>/``.
*Learn* learns GM1 from every demonstration there (``ddg.gm.learn_gm``); *Propose* runs it on the
shown view of the open scene, or on one rendered view of a library object or an uploaded mesh: each
proposal can be shown on the hand and the shown one simulated (and replayed) with that hand; for
the store's hand the proposals also become the candidates, so the EMs rank them and every tab sees
them.
"""

from __future__ import annotations

import re
import threading

import numpy as np

from ddg.errors import ConfigError, DdgError
from ddg.gm import GRASP_TYPES
from ddg_viz._hands import HandRig, hand
from ddg_viz._scene_data import Candidates
from ddg_viz.panels._base import Panel
from ddg_viz.panels.teach_object import TeachObject, library_object, uploaded_object
from ddg_viz.panels.teach_steps import TeachSteps

TOUCH_M = 0.005
"""Links nearer the object than this are listed as touching, m."""


def rpy_to_wxyz(rpy_deg) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_quat()
    return np.array([w, x, y, z])


def wxyz_to_rpy(q) -> np.ndarray:
    """Roll, pitch, yaw (extrinsic xyz, degrees); at ±90° pitch any split of roll and yaw that
    gives the rotation is returned (scipy's gimbal-lock warning is silenced)."""
    import warnings

    from scipy.spatial.transform import Rotation

    w, x, y, z = np.asarray(q, np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return Rotation.from_quat([x, y, z, w]).as_euler("xyz", degrees=True)


def parse_waypoint(text: str, dim: int) -> np.ndarray:
    """``dim`` numbers separated by commas or spaces (brackets allowed) → (dim,) float64."""
    parts = [p for p in re.split(r"[\s,\[\]]+", text.strip()) if p]
    try:
        vals = np.array([float(p) for p in parts], np.float64)
    except ValueError:
        raise ConfigError(f"the grasp must be {dim} numbers; got {text[:60]!r}") from None
    if vals.shape != (dim,) or not np.all(np.isfinite(vals)):
        raise ConfigError(f"the grasp must be {dim} finite numbers; got {len(vals)}")
    return vals


def start_pose(h, mesh_world) -> np.ndarray:
    """A first grasp to edit: the open hand 15 cm above the object's top, palm down."""
    g = np.zeros(7 + h.n_joints)
    lo, hi = mesh_world.bounds
    g[:3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + 0.15]
    from scipy.spatial.transform import Rotation

    rot, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [h.palm_normal])
    x, y, z, w = rot.as_quat()
    g[3:7] = [w, x, y, z]
    g[7:] = h.open_config
    return g


class TeachPanel(TeachSteps, Panel):
    key, title, tab = "teach", "Teach a grasp", "Teach"

    def build(self) -> None:
        self.hand_key = self.s.app.hand_name
        """What ``load_hand`` takes for the chosen hand: a built-in name or a spec path."""
        self.h = hand(self.hand_key)
        self.gui.add_markdown(
            "Pose the hand on an object (the open scene's, or a library object or your mesh "
            "under **Object**), **Test** it in simulation, **Save** a "
            "successful one as a demonstration, **Learn** a grasp model from the saved ones and "
            "**Propose** with it on any scene."
        )
        self.gui_hand = self.gui.add_dropdown(
            "Hand", tuple(self.s.app.teach_hands), initial_value=self.hand_key
        )
        self.gui_object = self.gui.add_markdown("*Teaching on the open scene's object.*")
        with self.gui.add_folder("Object", expand_by_default=False):
            self.gui_lib = self.gui.add_text("Library scene id", "can_000-0")
            self.gui_use_lib = self.gui.add_button("Use this library object")
            self.gui_upload = self.gui.add_upload_button(
                "Upload a mesh (OBJ, STL, PLY, GLB; metres, z up)",
                hint="it stands on the table at the origin: 0.15 kg, friction 1.0",
            )
            self.gui_use_open = self.gui.add_button("Use the open scene's object")
        self.gui_start = self.gui.add_button("Start: open hand above the object")
        self.gui_type = self.gui.add_dropdown("Grasp type", GRASP_TYPES, initial_value="power")
        self.gui_name = self.gui.add_text("Name", "my_grasp")
        self.gui_pos = self.gui.add_vector3("Wrist xyz (m)", (0.0, 0.0, 0.3), step=0.001)
        self.gui_rpy = self.gui.add_vector3("Wrist roll pitch yaw (°)", (0.0, 0.0, 0.0), step=0.5)
        self.gui_text = self.gui.add_text("Grasp (7 + D numbers)", "")
        self.gui_joint_folder = self.gui.add_folder("Joints", expand_by_default=False)
        with self.gui_joint_folder:
            self.gui_open = self.gui.add_button("Open preset")
            self.gui_close = self.gui.add_button("Closed preset")
        self.gui_joints: list = []
        self._joint_sliders()
        self.gui_contacts = self.gui.add_markdown("")
        self.gui_test = self.gui.add_button("Test in simulation", disabled=True)
        self.gui_save = self.gui.add_button("Save demonstration", disabled=True)
        self.gui_learn = self.gui.add_button("Learn GM1 from the saved demonstrations")
        self.gui_propose = self.gui.add_button(
            "Propose on the object", disabled=True,
            hint="the open scene's shown view, or one rendered view of a library object or mesh",
        )  # fmt: skip
        self.gui_pick = self.gui.add_slider("Show proposal", 1, 2, 1, 1, disabled=True)
        self.gui_sim = self.gui.add_button("Simulate the shown proposal", disabled=True)
        self.gui_cancel = self.gui.add_button("Cancel", disabled=True)
        self.gui_status = self.gui.add_markdown("")
        self.grasp: np.ndarray | None = None
        self.tested: dict | None = None
        self.saved: list = []
        self.gm = None
        self.proposed: Candidates | None = None
        self.rig: HandRig | None = None
        self.shown: int | None = None
        self._proposal_scene = None
        self.obj: TeachObject | None = None
        """The chosen library object or uploaded mesh (None: the open scene's object)."""
        self.obj_node = None
        self.proposal_cloud = None
        self._open: tuple | None = None
        self.proposal_rig: HandRig | None = None
        self.sim_result: str | None = None
        self.gizmo = None
        self.worker: threading.Thread | None = None
        self._cancel = threading.Event()
        self._dist = None
        self._dist_scene = None

        self.gui_hand.on_update(
            lambda _e: self._quiet or self.s.guard("Teach", self.set_hand, self.gui_hand.value)
        )
        self.gui_use_lib.on_click(lambda _e: self.s.guard("Teach", self.use_library))
        self.gui_use_open.on_click(lambda _e: self.s.guard("Teach", self.set_object, None))

        @self.gui_upload.on_upload
        def _(e) -> None:
            f = e.target.value
            self.s.guard("Teach", self.use_upload, f.name, f.content)

        self.gui_start.on_click(lambda _e: self.s.guard("Teach", self.start))
        self.gui_pos.on_update(lambda _e: self._quiet or self.s.guard("Teach", self._from_fields))
        self.gui_rpy.on_update(lambda _e: self._quiet or self.s.guard("Teach", self._from_fields))
        self.gui_text.on_update(lambda _e: self._quiet or self.s.guard("Teach", self._from_text))
        self.gui_open.on_click(lambda _e: self.s.guard("Teach", self.preset, "open"))
        self.gui_close.on_click(lambda _e: self.s.guard("Teach", self.preset, "closed"))
        self.gui_test.on_click(lambda _e: self._background("Test", self.test))
        self.gui_save.on_click(lambda _e: self._background("Save", self.save))
        self.gui_learn.on_click(lambda _e: self._background("Learn", self.learn))
        self.gui_propose.on_click(lambda _e: self._background("Propose", self.propose))
        self.gui_pick.on_update(
            lambda _e: self._quiet or self.s.guard("Teach", self.show_proposal, self.gui_pick.value)
        )
        self.gui_sim.on_click(lambda _e: self._background("Simulate", self.simulate_proposal))
        self.gui_cancel.on_click(lambda _e: self._cancel.set())

    # -- the hand ----------------------------------------------------------------------------

    def _joint_sliders(self) -> None:
        """A slider per joint of the chosen hand, followers of a coupling disabled."""
        for sl in self.gui_joints:
            sl.remove()
        followers = {c.joint for c in self.h.spec.coupling}
        with self.gui_joint_folder:
            self.gui_joints = [
                self.gui.add_slider(
                    n, float(lo), float(hi), 0.01, float(q0), disabled=n in followers
                )  # fmt: skip
                for n, lo, hi, q0 in zip(
                    self.h.joint_names, self.h.lower, self.h.upper, self.h.open_config, strict=True
                )  # fmt: skip
            ]
        for j, sl in enumerate(self.gui_joints):
            sl.on_update(lambda _e, j=j: self._quiet or self.s.guard("Teach", self._joint, j))

    def set_hand(self, key: str) -> None:
        """Teach with hand ``key`` (one of the app's teach hands): its sliders, presets and
        demonstration folder; what was being edited, tested, learned or proposed is dropped."""
        if key not in self.s.app.teach_hands:
            raise ConfigError(f"hand {key!r}: expected one of {', '.join(self.s.app.teach_hands)}")
        if key == self.hand_key:
            return
        self.hand_key, self.h = key, hand(key)
        with self.quiet():
            self.gui_hand.value = key
        for rig in (self.rig, self.proposal_rig):
            if rig is not None:
                rig.remove()
        self.rig = self.proposal_rig = None
        self.grasp = self.tested = self.gm = self.proposed = None
        self._joint_sliders()
        for b in (self.gui_test, self.gui_save, self.gui_propose, self.gui_pick, self.gui_sim):
            b.disabled = True
        self.gui_contacts.content = ""
        self.gui_status.content = (
            f"hand **{self.h.name}**: {self.h.n_joints} joints, {len(self.h.links)} links; "
            f"demonstrations go to {self.demo_dir()}"
        )
        if self.obj is not None or (self.s.bundle is not None
                                    and self.s.bundle.object_mesh is not None):  # fmt: skip
            self.start()

    # -- the object --------------------------------------------------------------------------

    def subject(self) -> TeachObject:
        """What is taught on: the chosen library object or uploaded mesh, else the open scene's."""
        if self.obj is not None:
            return self.obj
        b = self.s.bundle
        if b is None or b.object_mesh is None:
            raise DdgError(
                "open a scene first (Browse), or choose a library object or upload a mesh (Object)"
            )
        if self._open is None or self._open[0] is not b:
            self._open = (b, TeachObject(b.scene, None, b.object_mesh, "scene"))
        return self._open[1]

    def set_object(self, obj: TeachObject | None) -> None:
        """Teach on ``obj`` (None: the open scene's object again): drawn in place of the open
        scene's object and cloud, the grasp restarted above it."""
        self._drop_object()
        self.obj = obj
        self.tested = None
        self.gui_save.disabled = True
        self.gui_sim.disabled = self.gui_pick.disabled = True
        self._store_layers(obj is None)
        if obj is not None:
            self.obj_node = self.scene.add_mesh_simple(
                "/teach/object", obj.mesh.vertices.astype(np.float32),
                obj.mesh.faces.astype(np.uint32), color=(150, 155, 170),
            )  # fmt: skip
            lo, hi = obj.mesh.bounds
            self.s.frame_camera(((lo + hi) / 2, float(np.linalg.norm(hi - lo)) / 2))
        else:
            self.s.frame_camera()
        self.gui_object.content = f"Teaching on {self.subject().label}."
        self.start()

    def _drop_object(self) -> None:
        """Remove the chosen object's mesh and the cloud proposed on."""
        for name in ("obj_node", "proposal_cloud"):
            node = getattr(self, name)
            if node is not None:
                node.remove()
                setattr(self, name, None)

    def _store_layers(self, visible: bool) -> None:
        """Show or hide the open scene's object and cloud (the Scene tab's nodes)."""
        panel = self.s.panels.get("scene")
        for key in ("mesh", "cloud"):
            node = getattr(panel, "nodes", {}).get(key) if panel is not None else None
            if node is not None:
                node.visible = visible

    def use_library(self) -> None:
        self.set_object(library_object(self.gui_lib.value))

    def use_upload(self, name: str, content: bytes) -> None:
        self.set_object(uploaded_object(name, content, self.s.app.record_dir / "uploads"))

    # -- editing -----------------------------------------------------------------------------

    def start(self) -> None:
        """Begin a grasp on the object from the open hand above it."""
        mesh = self.subject().mesh
        gm = self.s.panels.get("gm")
        if gm is not None and gm.gui_show.value:  # the candidates would hide the taught hand
            gm.gui_show.value = False
            gm.on_rank()
        if self.proposal_rig is not None:
            self.proposal_rig.set_visible(False)
        self.set_grasp(start_pose(self.h, mesh))

    def set_grasp(self, g: np.ndarray) -> None:
        """Show and read out grasp ``g`` (7 + D; joints clipped to limits, couplings applied)."""
        g = np.array(g, np.float64)
        if g.shape != (7 + self.h.n_joints,):
            raise ConfigError(f"the grasp has {g.size} numbers; expected {7 + self.h.n_joints}")
        g[3:7] /= np.linalg.norm(g[3:7])
        g[7:] = self.h.apply_coupling(np.clip(g[7:], self.h.lower, self.h.upper))
        self.grasp = g
        self.tested = None
        self.gui_save.disabled = True
        self.gui_test.disabled = False
        with self.quiet():
            self.gui_pos.value = tuple(round(float(v), 4) for v in g[:3])
            self.gui_rpy.value = tuple(round(float(v), 2) for v in wxyz_to_rpy(g[3:7]))
            self.gui_text.value = ", ".join(f"{v:.4f}" for v in g)
            for sl, q in zip(self.gui_joints, g[7:], strict=True):
                sl.value = float(q)
        self._draw()

    def _from_fields(self) -> None:
        if self.grasp is None:
            return
        g = self.grasp.copy()
        g[:3] = self.gui_pos.value
        g[3:7] = rpy_to_wxyz(self.gui_rpy.value)
        self.set_grasp(g)

    def _from_text(self) -> None:
        self.set_grasp(parse_waypoint(self.gui_text.value, 7 + self.h.n_joints))

    def _joint(self, j: int) -> None:
        if self.grasp is None:
            return
        g = self.grasp.copy()
        g[7 + j] = self.gui_joints[j].value
        self.set_grasp(g)

    def preset(self, which: str) -> None:
        """The hand's open pre-shape, or it closed by its closing motion, at the same wrist."""
        if self.grasp is None:
            raise DdgError("start a grasp first")
        g = self.grasp.copy()
        q = self.h.open_config
        g[7:] = q if which == "open" else q + self.h.close_amount
        self.set_grasp(g)

    def _draw(self) -> None:
        g = self.grasp
        with self.s.api.atomic():
            if self.rig is None:
                self.rig = HandRig(
                    self.scene, "/teach/hand", self.h.name, color=(90, 160, 230), opacity=0.6
                )  # fmt: skip - the object shows through the hand
            self.rig.set_visible(True)
            self.rig.pose(g)
            if self.gizmo is not None:
                self.gizmo.visible = True
            if self.gizmo is None:
                self.gizmo = self.scene.add_transform_controls(
                    "/teach/wrist", scale=0.12, position=tuple(g[:3]), wxyz=tuple(g[3:7])
                )

                @self.gizmo.on_update
                def _(_e) -> None:
                    if self.grasp is None:
                        return
                    w = self.grasp.copy()
                    w[:3], w[3:7] = self.gizmo.position, self.gizmo.wxyz
                    self.s.guard("Teach", self.set_grasp, w)
            else:
                self.gizmo.position, self.gizmo.wxyz = tuple(g[:3]), tuple(g[3:7])
        self.gui_contacts.content = self.contacts_md()

    def link_distances(self) -> np.ndarray:
        """(L,) signed distance of each hand link to the object, m (negative: inside)."""
        from ddg.gm.demos import ObjectDistance, link_distances

        sub = self.subject()
        if self._dist_scene is not sub:
            self._dist, self._dist_scene = ObjectDistance(sub.mesh), sub
        return link_distances(self.h, self.grasp, self._dist)

    def contacts_md(self) -> str:
        d = self.link_distances()
        touch = [(n, v) for n, v in zip(self.h.links, d, strict=True) if v < TOUCH_M]
        if not touch:
            return f"*No link within {TOUCH_M * 1000:.0f} mm of the object (nearest " \
                   f"{d.min() * 1000:.1f} mm).*"  # fmt: skip
        rows = [f"| {n} | {'**' if v < 0 else ''}{v * 1000:+.1f}{'**' if v < 0 else ''} |"
                for n, v in sorted(touch, key=lambda t: t[1])]  # fmt: skip
        return "| link touching | mm (− inside) |\n| --- | ---: |\n" + "\n".join(rows)

    def on_scene(self) -> None:
        if self.obj is not None:  # a scene opened from Browse: teach on its object again
            self.obj = None
            self._drop_object()
            self._store_layers(True)
        if self.s.bundle is not None:
            self.gui_object.content = f"Teaching on {self.subject().label}."
        self.tested = None
        self.gui_save.disabled = True
        if self.proposal_rig is not None:
            self.proposal_rig.set_visible(False)
        self.gui_sim.disabled = self.gui_pick.disabled = True
        if self.rig is not None and self.grasp is not None:
            self.gui_contacts.content = self.contacts_md()

    def close(self) -> None:
        self._cancel.set()
