"""The Teach workspace's long steps, each run in the background with progress and Cancel: the
trial of the authored grasp (*Test*), the demonstration file (*Save*), GM1 learned from the saved
ones (*Learn*), its proposals on the object (*Propose*, one shown at a time on the hand) and the
trial of the shown proposal (*Simulate*). Mixed into :class:`ddg_viz.panels.teach.TeachPanel`.
"""

from __future__ import annotations

import re
import threading
import time

import numpy as np

from ddg.errors import ConfigError, DdgError
from ddg.gm import GRASP_TYPES
from ddg_viz._hands import HandRig
from ddg_viz._scene_data import Candidates
from ddg_viz.panels.teach_object import TeachObject

NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")
"""A demonstration's name (it names the file)."""


def free_path(folder, stem: str, suffix: str):
    """``folder/stem+suffix``, else the first free ``stem-N`` (N = 2, 3, …), created empty
    (exclusively) so that no other page takes it; ``folder`` is created."""
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10_000):
        path = folder / (f"{stem}{suffix}" if n == 1 else f"{stem}-{n}{suffix}")
        try:
            path.open("x").close()
            return path
        except FileExistsError:
            continue
    raise DdgError(f"no free file name for {stem}{suffix} in {folder}")


class TeachSteps:
    """Test, Save, Learn, Propose and Simulate (needs the TeachPanel's handles and state)."""

    def _background(self, what: str, fn) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.s.notify(what, "another step of this page is still running")
            return
        self._cancel.clear()

        def run() -> None:
            t0 = time.perf_counter()
            self.gui_cancel.disabled = False
            self.gui_status.content = f"*{what} …*"
            try:
                out = self.s.guard(what, fn)
                if self._cancel.is_set():
                    self.gui_status.content = f"{what} cancelled"
                elif out is not None:
                    self.gui_status.content = f"{out} ({time.perf_counter() - t0:.1f} s)"
            finally:
                self.gui_cancel.disabled = True

        self.worker = threading.Thread(target=run, daemon=True)
        self.worker.start()

    def wait(self, timeout: float = 120.0) -> None:
        if self.worker is not None:
            self.worker.join(timeout)

    def test(self) -> str:
        """The paper's trial of the grasp's approach; a recorded trial goes to Replay."""
        from ddg.gm.demos import demo_waypoints
        from ddg.sim import simulate

        if self.grasp is None:
            raise DdgError("start a grasp first")
        sub = self.subject()
        w = demo_waypoints(self.h, self.grasp)
        trial = simulate(sub.target(self.hand_key), w)
        if self._cancel.is_set():
            return None
        self.tested = {"grasp": self.grasp.copy(), "outcome": trial.outcome,
                       "cause": trial.cause, "subject": sub}  # fmt: skip
        self.gui_save.disabled = not trial.success
        self._replay(trial, "taught grasp", w, sub)
        cause = f" ({trial.cause})" if trial.cause else ""
        more = "; **Save** keeps it" if trial.success else "; only a success can be saved"
        return f"trial: **{trial.outcome}**{cause}{more}"

    def demo_dir(self):
        return self.s.app.record_dir / "demos" / self.h.name

    def save(self) -> str:
        """Write the tested, successful grasp as a demonstration (never overwriting a file)."""
        from ddg.gm.demos import demo_waypoints, record_demonstration

        t = self.tested
        sub = self.subject()
        if (t is None or t["outcome"] != "success" or not np.array_equal(t["grasp"], self.grasp)
                or t["subject"] is not sub):  # fmt: skip
            raise DdgError("test the grasp first: only a successful trial can be saved")
        name = self.gui_name.value.strip()
        if not NAME.match(name):
            raise ConfigError(
                f"name {name!r}: use 1-64 letters, digits, '_' or '-' (it names the file)"
            )
        w = demo_waypoints(self.h, self.grasp)
        demo, _ = record_demonstration(sub.scene, sub.model(), w, self.gui_type.value,
                                       self.hand_key, name=name)  # fmt: skip
        folder = self.demo_dir()
        path = free_path(folder, name, ".npz")
        demo.save(path)
        self.saved.append(path)
        return f"saved **{path.name}** ({len(demo.cloud)} cloud points) in {folder}"

    def learn(self) -> str:
        """GM1 from every demonstration in the demonstration folder."""
        from ddg.gm._learn import learn_gm, load_demo_dir

        demos = load_demo_dir(self.demo_dir())
        if self._cancel.is_set():
            return None
        gm = learn_gm(demos, "gm1")
        if self._cancel.is_set():
            return None
        path = self.s.app.record_dir / f"taught-gm1-{self.h.name}.npz"
        gm.save(path)
        self.gm = gm
        self.gui_propose.disabled = False
        return f"learned GM1 from {len(demos)} demonstrations; wrote {path.name}"

    def propose(self) -> str:
        """The learned GM's proposals: on the shown view of the open scene (for the store's
        hand they become the candidates), or on one rendered view of the chosen library object
        or uploaded mesh (its cloud drawn)."""
        s = self.s
        if self.gm is None:
            raise DdgError("learn a grasp model first")
        sub = self.subject()
        if sub.source == "scene":
            b, vid = s.bundle, s.view_id
            if vid is None:
                raise DdgError(f"{b.scene_id} has no view to propose on")
            cloud, eye, where = b.cloud(vid), b.view(vid).T_world_cam[:3, 3], f"view {vid}"
        else:
            from ddg.capture import capture_scene

            cap = capture_scene(sub.scene, sub.model(), n_views=1)
            if not cap.views:
                raise DdgError(f"{sub.label}: the rendered view sees too little of the object")
            v, vid = cap.views[0], 0
            cloud, eye, where = v.cloud.points, v.view.position, "a rendered view"
            self.proposal_cloud = self.scene.add_point_cloud(
                "/teach/cloud", cloud.astype(np.float32), colors=(40, 170, 120), point_size=0.004
            )
        props = self.gm.propose(cloud, eye, rng=0, per_type=10)
        if self._cancel.is_set():
            return None
        m = len(props)
        if m == 0:
            self.proposed = None
            return f"the taught GM1 found no grasp on {sub.scene.scene_id} ({where})"
        cands = Candidates(
            waypoints=np.asarray(props.waypoints), grasp_type=np.asarray(props.grasp_type),
            likelihood=np.asarray(props.likelihood), gm_rank=np.asarray(props.rank),
            outcome=[None] * m, cause=[None] * m, grasp_id=np.full(m, -1),
            view_id=np.full(m, vid), stored_em={}, source="taught GM1 live", proposals=props,
            proposing_view=int(vid),
        )  # fmt: skip
        own = self.hand_key == s.app.hand_name and sub.source == "scene"
        if own:  # the store's hand on a store scene: every tab (EMs, Replay, Tune, Why) sees them
            for key in ("replay", "tune", "compare", "why"):
                p = s.panels.get(key)
                if p is not None:
                    p.on_scene()
            s.set_candidates(cands)
        self.proposed = cands
        self._proposal_scene = sub
        with self.quiet():
            self.gui_pick.max = max(m, 2)
            self.gui_pick.value = 1
        self.gui_pick.disabled = m < 2
        self.gui_sim.disabled = False
        self.show_proposal(1)
        shown = "Scene tab" if own else f"shown on the {self.h.name} hand"
        return f"the taught GM1 proposed {m} grasps on {sub.scene.scene_id} {where} ({shown})"

    def show_proposal(self, k: int) -> None:
        """Pose the proposal hand at the final waypoint of the k-th proposal (1 = the GM's best)."""
        c = self.proposed
        if c is None:
            raise DdgError("propose first")
        order = np.argsort(c.gm_rank, kind="stable")
        i = int(order[min(max(int(k), 1), len(c)) - 1])
        self.shown = i
        with self.s.api.atomic():
            if self.proposal_rig is None:
                self.proposal_rig = HandRig(self.scene, "/teach/proposal", self.hand_key,
                                            color=(235, 150, 60), opacity=0.8)  # fmt: skip
            self.proposal_rig.set_visible(True)
            self.proposal_rig.pose(c.waypoints[i][-1])
        if self.rig is not None:
            self.rig.set_visible(False)
        if self.gizmo is not None:
            self.gizmo.visible = False
        self.gui_status.content = (
            f"proposal **{k}** of {len(c)}: {GRASP_TYPES[int(c.grasp_type[i])]}, "
            f"log-likelihood {float(c.likelihood[i]):.1f}; **Simulate** runs its trial"
        )

    def simulate_proposal(self) -> str:
        """The paper's trial of the shown proposal with the chosen hand, replayed in Replay."""
        from ddg.sim import simulate

        c = self.proposed
        if c is None or self.shown is None:
            raise DdgError("propose first")
        sub = self.subject()
        if sub is not self._proposal_scene:
            raise DdgError("the proposals were made on another object; propose again")
        w = c.waypoints[self.shown]
        trial = simulate(sub.target(self.hand_key), w, grasp_type=int(c.grasp_type[self.shown]))
        if self._cancel.is_set():
            return None
        k = int(self.gui_pick.value)
        self.sim_result = trial.cause or trial.outcome
        self._replay(trial, f"taught GM1 proposal {k}", w, sub)
        cause = f" ({trial.cause})" if trial.cause else ""
        return (f"proposal {k} on {sub.scene.scene_id} with {self.h.name}: "
                f"**{trial.outcome}**{cause}")  # fmt: skip

    def _replay(self, trial, title: str, waypoints, sub: TeachObject) -> None:
        """Show a Teach trial in Replay, with the chosen hand and the object it ran on."""
        replay = self.s.panels.get("replay")
        if replay is None:
            return
        rec = trial.recording
        if (rec is None or rec.n_frames == 0) and trial.outcome != "collided":
            return
        obj = None if sub.source == "scene" else (sub, sub.mesh_local)
        replay.show_trial(rec, title, trial.outcome, trial.cause, waypoints,
                          hand_name=self.hand_key, trial_object=obj)  # fmt: skip
