"""The paper's grasp trial: table precheck, approach, close, lift 1 m, hold 2 s.

The hand is a free body welded to a mocap body (the original simulator's arrangement); the trial
moves the mocap and sets the position actuators' targets every ``control_every`` physics steps
and lets ``mj_step`` run the steps between in C, so Python costs little next to the physics.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from ddg.errors import HandError
from ddg.sim._assembly import SimModel
from ddg.sim._config import Cause, Outcome, Phase, TrialConfig
from ddg.sim._path import dense_path_parameters, interpolate_path, min_jerk, segment_lengths
from ddg.sim._recipe import resolve_target
from ddg.sim._recording import RecordingBuilder, TrialRecording

__all__ = ["TrialHook", "TrialResult", "simulate"]

TrialHook = Callable[[str, mujoco.MjModel, mujoco.MjData], None]
"""Called as ``hook(phase_name, model, data)`` when a phase starts (tests inject faults here)."""

_BAD_WARNINGS = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
    ]
)
_NAN4 = (float("nan"),) * 4
_NO_CONTACTS = np.zeros(0, dtype=np.int64)
_EMPTY_CONTACTS = (np.empty((0, 3)), np.empty((0, 3)), np.empty(0), np.empty(0, dtype=np.int64))
_JACOBIAN = {
    "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
    "dense": mujoco.mjtJacobian.mjJAC_DENSE,
    "auto": mujoco.mjtJacobian.mjJAC_AUTO,
}


@dataclass
class TrialResult:
    """What one trial gave.

    Attributes:
        outcome: "success", "failure" or "collided" (see ``OUTCOMES``).
        cause: failure cause (see ``CAUSES``), None for a success.
        lift_drift: (dt_lift m, dr_lift rad, dt_hold m, dr_hold rad): how far the object moved
            relative to the wrist from the end of closing to the end of the lift / of the hold;
            NaN for phases the trial did not reach.
        n_steps: physics steps run (0 when the precheck collided).
        sim_time: simulated time, s.
        wall_time: wall-clock time of the whole call, s.
        pushed: the object moved more than the push threshold before closure.
        grasp_type: the grasp type given with the grasp, or None.
        recording: the replay recording, None when not recorded or no dynamics ran.
    """

    outcome: str
    cause: str | None
    lift_drift: tuple[float, float, float, float]
    n_steps: int
    sim_time: float
    wall_time: float
    pushed: bool = False
    grasp_type: int | None = None
    recording: TrialRecording | None = None

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.SUCCESS

    def to_dict(self) -> dict:
        """JSON-ready summary (no recording); NaN drifts become None."""
        return {
            "outcome": self.outcome,
            "cause": self.cause,
            "lift_drift": [None if np.isnan(v) else float(v) for v in self.lift_drift],
            "n_steps": int(self.n_steps),
            "sim_time": float(self.sim_time),
            "wall_time": float(self.wall_time),
            "pushed": bool(self.pushed),
            "grasp_type": None if self.grasp_type is None else int(self.grasp_type),
        }


class _Unstable(Exception):
    """Internal: the physics blew up (NaN, MuJoCo warning, absurd speed)."""


def _grasp_arrays(grasp) -> tuple[np.ndarray, int | None]:
    if hasattr(grasp, "waypoints"):
        gt = getattr(grasp, "grasp_type", None)
        return np.asarray(grasp.waypoints), None if gt is None else int(gt)
    return np.asarray(grasp), None


def _rel_pose(xpos: np.ndarray, xmat: np.ndarray, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Pose of body b in body a's frame: (position (3,), rotation (3, 3))."""
    Ra = xmat[a].reshape(3, 3)
    return Ra.T @ (xpos[b] - xpos[a]), Ra.T @ xmat[b].reshape(3, 3)


def _drift(ref, cur) -> tuple[float, float]:
    dt = float(np.linalg.norm(cur[0] - ref[0]))
    c = 0.5 * (np.trace(ref[1].T @ cur[1]) - 1.0)
    return dt, float(np.arccos(np.clip(c, -1.0, 1.0)))


class _Runner:
    """Drives one trial on a SimModel's data; owns step counting, checks and recording."""

    def __init__(self, sm: SimModel, config: TrialConfig, hook: TrialHook | None) -> None:
        self.sm, self.m, self.d, self.ids, self.cfg = sm, sm.model, sm.data, sm.ids, config
        self.hook = hook
        self.n_steps = 0
        self.tick = 0
        self.rec = RecordingBuilder() if config.record else None
        self.phase = Phase.APPROACH
        self.warn_baseline = 0
        ob, hd = sm.object_dof, sm.ids.free_dof_adr
        self._watch_dofs = np.r_[ob : ob + 6, hd : hd + 6]
        self._watched = np.empty(12)
        # Views into MjData's memory (stable for its lifetime): no per-tick attribute lookups.
        self._qvel = self.d.qvel
        self._warnings = self.d.warning.number
        self._finger_dofs = np.asarray(sm.ids.dof_adr)
        self._link_geom = sm.geom_link >= 0
        self._elliptic = self.m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._rest = (config.rest_speed**2, config.rest_angular_speed**2, config.settle_speed)

    def phase_start(self, name: str) -> None:
        if self.hook is not None:
            self.hook(name, self.m, self.d)

    def check(self) -> None:
        w = self._warnings
        if int(w[_BAD_WARNINGS[0]]) + int(w[_BAD_WARNINGS[1]]) + int(w[_BAD_WARNINGS[2]]) > (
            self.warn_baseline
        ):
            raise _Unstable
        v = np.take(self._qvel, self._watch_dofs, out=self._watched)
        if not np.abs(v, out=v).max() < self.cfg.max_speed:  # also catches NaN
            raise _Unstable

    def step(self, phase: int) -> None:
        mujoco.mj_step(self.m, self.d, self.cfg.control_every)
        self.n_steps += self.cfg.control_every
        self.tick += 1
        self.check()
        if self.rec is not None and self.tick % self.cfg.record_every == 0:
            self.record(phase)

    def at_rest(self) -> bool:
        """The object, the wrist and the fingers all below the config's rest speeds."""
        v = self._qvel
        lin2, ang2, joint = self._rest
        for a in (self.sm.object_dof, self.ids.free_dof_adr):
            lin, ang = v[a : a + 3], v[a + 3 : a + 6]
            if lin @ lin >= lin2 or ang @ ang >= ang2:
                return False
        return float(np.abs(v[self._finger_dofs]).max()) < joint

    def hand_object_contacts(self) -> np.ndarray:
        """Indices of the current hand–object contacts."""
        if self.d.ncon == 0:
            return _NO_CONTACTS
        g = self.d.contact.geom
        obj, hand = self.sm.object_geom_mask, self._link_geom
        a, b = g[:, 0], g[:, 1]
        return np.flatnonzero((obj[a] & hand[b]) | (obj[b] & hand[a]))

    def record(self, phase: int) -> None:
        d, ids, sm = self.d, self.ids, self.sm
        idx = self.hand_object_contacts()
        if len(idx):
            c = d.contact
            g = c.geom[idx]
            frame = c.frame[idx, :3]
            pos = c.pos[idx]
            # MuJoCo's normal points from geom1 to geom2; flip it where the object is geom1.
            obj_first = sm.object_geom_mask[g[:, 0]]
            normal = np.where(obj_first[:, None], -frame, frame)
            links = sm.geom_link[np.where(obj_first, g[:, 1], g[:, 0])]
            if self._elliptic:
                # What mj_contactForce returns for elliptic cones: the contact-frame force is
                # stored in efc_force, normal component first (none for an inactive contact).
                adr = c.efc_address[idx]
                force = np.where(adr >= 0, d.efc_force[np.maximum(adr, 0)], 0.0)
            else:
                force = np.empty(len(idx))
                f6 = np.zeros(6)
                for j, ci in enumerate(idx):
                    mujoco.mj_contactForce(self.m, d, int(ci), f6)
                    force[j] = f6[0]
        else:
            pos, normal, force, links = _EMPTY_CONTACTS
        q, oq, fq = d.qpos, sm.object_qpos, ids.free_qpos_adr
        self.rec.add(
            float(d.time),
            phase,
            q[fq : fq + 7].copy(),
            q[ids.qpos_adr],
            q[oq : oq + 7].copy(),
            (pos, normal, force, links),
        )

    def rel_pose(self):
        return _rel_pose(self.d.xpos, self.d.xmat, self.ids.root_body_id, self.sm.object_body)

    def moved_since(self, ref) -> float:
        """How far the object moved relative to the wrist since ``ref`` (a rel_pose), m."""
        xpos, a = self.d.xpos, self.ids.root_body_id
        offset = self.d.xmat[a].reshape(3, 3).T @ (xpos[self.sm.object_body] - xpos[a])
        return float(np.linalg.norm(offset - ref[0]))


def _precheck(sm: SimModel, w: np.ndarray, cfg: TrialConfig) -> bool:
    """True when the hand, posed kinematically along the densely sampled path, touches the table.

    Only hand–table contacts count (the object is ignored), and a hand geom centre below the
    table top counts too (a pose entirely under the table has no contact with its box).
    """
    m, d, ids = sm.model, sm.data, sm.ids
    s = dense_path_parameters(
        w, cfg.precheck_spacing, cfg.precheck_angle, cfg.precheck_joint_step, cfg.rotation_length
    )
    pos, quat, joints = interpolate_path(w, s, cfg.rotation_length)
    mujoco.mj_resetData(m, d)
    table = sm.table_geom
    hand_geoms = ids.geom_ids
    hand_mask = sm.hand_geom_mask
    # Collide only the hand geoms that touch the table (as their own contype/conaffinity say)
    # with the table: the object's and the hand's own pairs are not computed at all.
    contype, conaffinity = m.geom_contype.copy(), m.geom_conaffinity.copy()
    table_pairs = hand_mask & (
        ((contype & conaffinity[table]) | (contype[table] & conaffinity)) != 0
    )
    try:
        m.geom_contype[:] = table_pairs
        m.geom_conaffinity[:] = 0
        m.geom_conaffinity[table] = 1
        return _swept_into_table(m, d, ids, pos, quat, joints, table, hand_geoms, hand_mask)
    finally:
        m.geom_contype[:] = contype
        m.geom_conaffinity[:] = conaffinity


def _swept_into_table(m, d, ids, pos, quat, joints, table, hand_geoms, hand_mask) -> bool:
    fq = ids.free_qpos_adr
    for p, q, j in zip(pos, quat, joints, strict=True):
        d.qpos[fq : fq + 3] = p
        d.qpos[fq + 3 : fq + 7] = q
        d.qpos[ids.qpos_adr] = j
        mujoco.mj_kinematics(m, d)
        if np.any(d.geom_xpos[hand_geoms, 2] < 0.0):
            return True
        mujoco.mj_collision(m, d)
        if d.ncon:
            g = d.contact.geom
            hit = ((g[:, 0] == table) & hand_mask[g[:, 1]]) | (
                (g[:, 1] == table) & hand_mask[g[:, 0]]
            )
            if hit.any():
                return True
    return False


def _approach_ticks(w: np.ndarray, cfg: TrialConfig) -> int:
    length = float(segment_lengths(w, cfg.rotation_length).sum())
    duration = np.clip(
        length / cfg.approach_speed, cfg.approach_min_duration, cfg.approach_max_duration
    )
    return max(1, int(np.ceil(duration / cfg.control_dt)))


def simulate(
    target,
    grasp,
    config: TrialConfig | None = None,
    grasp_type: int | None = None,
    hook: TrialHook | None = None,
) -> TrialResult:
    """Run the paper's grasp trial.

    Args:
        target: a :class:`ddg.scene.Scene` or an :class:`ObjectRecipe` (its model is built and
            cached per process), or a :class:`SimModel` from :func:`build_model`.
        grasp: waypoints (W, 7+D) in the world frame, W >= 1 (the paper: 10), or an object with
            ``.waypoints`` (and optionally ``.grasp_type``).
        config: trial settings (default :class:`TrialConfig`).
        grasp_type: grasp type index stored with the result (overrides the grasp's own).
        hook: called at each phase start as ``hook(name, model, data)`` (fault injection).

    Returns:
        A :class:`TrialResult`. MuJoCo instabilities become cause ``sim_unstable``; wrong
        waypoints raise :class:`ddg.errors.HandError` (the hand's validation).
    """
    t_wall = time.perf_counter()
    cfg = config or TrialConfig()
    sm = resolve_target(target, cfg)
    if abs(sm.model.opt.timestep - cfg.timestep) > 1e-12:
        sm.model.opt.timestep = cfg.timestep
    sm.model.opt.jacobian = _JACOBIAN[cfg.jacobian]
    waypoints, own_type = _grasp_arrays(grasp)
    if waypoints.ndim == 1:
        waypoints = waypoints[None]  # one waypoint: a grasp with no approach
    if waypoints.ndim != 2:
        raise HandError(
            f"a grasp is waypoints of shape (W, {sm.hand.waypoint_dim}); got {waypoints.shape}"
        )
    w = sm.hand.validate_waypoints(waypoints)
    gtype = grasp_type if grasp_type is not None else own_type

    def result(outcome, cause, drift, run=None, pushed=False) -> TrialResult:
        rec = None
        if run is not None and run.rec is not None:
            run.record(run.phase)
            rec = run.rec.build(sm.hand.n_joints)
        n = 0 if run is None else run.n_steps
        return TrialResult(
            outcome,
            cause,
            drift,
            n,
            n * cfg.timestep,
            time.perf_counter() - t_wall,
            pushed,
            gtype,
            rec,
        )

    if _precheck(sm, w, cfg):
        return result(Outcome.COLLIDED, Cause.COLLIDED_TABLE, _NAN4)

    run = _Runner(sm, cfg, hook)
    drift = list(_NAN4)
    pushed = False
    try:
        pushed, cause = _dynamics(run, w, drift)
    except _Unstable:
        return result(Outcome.FAILURE, Cause.SIM_UNSTABLE, tuple(drift), run, pushed)
    if cause is None:
        return result(Outcome.SUCCESS, None, tuple(drift), run, pushed)
    # A failure after the object was shoved before closure is blamed on the push.
    cause = Cause.OBJECT_PUSHED if pushed else cause
    return result(Outcome.FAILURE, cause, tuple(drift), run, pushed)


def _dynamics(run: _Runner, w: np.ndarray, drift: list[float]) -> tuple[bool, str | None]:
    """Phases 2–5 on a fresh state; fills ``drift``; returns (pushed, failure cause or None)."""
    sm, m, d, ids, cfg = run.sm, run.m, run.d, run.ids, run.cfg
    hand = sm.hand
    mujoco.mj_resetData(m, d)
    ids.set_state(d, w[0])
    mujoco.mj_forward(m, d)
    run.warn_baseline = int(d.warning.number[_BAD_WARNINGS].sum())
    obj0 = d.qpos[sm.object_qpos : sm.object_qpos + 7].copy()
    z_rest = float(obj0[2])
    if run.rec is not None:
        run.record(Phase.APPROACH)

    # Approach: mocap and joint targets along the path at a fixed speed.
    run.phase_start("approach")
    n = _approach_ticks(w, cfg)
    pos, quat, joints = interpolate_path(w, np.arange(1, n + 1) / n, cfg.rotation_length)
    ctrl = joints[:, ids.actuated]
    mid, act = ids.mocap_id, ids.actuator_ids
    for k in range(n):
        d.mocap_pos[mid] = pos[k]
        d.mocap_quat[mid] = quat[k]
        d.ctrl[act] = ctrl[k]
        run.step(Phase.APPROACH)
    obj = d.qpos[sm.object_qpos : sm.object_qpos + 7]
    moved = float(np.linalg.norm(obj[:3] - obj0[:3]))
    turned = 2.0 * float(np.arccos(np.clip(abs(np.dot(obj[3:], obj0[3:])), 0.0, 1.0)))
    pushed = moved > cfg.push_threshold or turned > cfg.push_angle

    if cfg.relax_wrist:  # the weld's pull towards a target inside the object ends here
        d.mocap_pos[mid] = d.xpos[ids.root_body_id]
        d.mocap_quat[mid] = d.xquat[ids.root_body_id]

    # Close: ramp the targets to the closing targets, then wait for the fingers to settle.
    run.phase = Phase.CLOSE
    run.phase_start("close")
    q_final = w[-1, 7:]
    q_close = hand.close_target(q_final)
    n_ramp = max(1, int(round(cfg.close_ramp / cfg.control_dt)))
    n_close = max(n_ramp, int(round(cfg.close_duration / cfg.control_dt)))
    u = min_jerk(np.arange(1, n_ramp + 1) / n_ramp)[:, None]
    ramp = (q_final + u * (q_close - q_final))[:, ids.actuated]
    for k in range(n_close):
        if k < n_ramp:
            d.ctrl[act] = ramp[k]
        run.step(Phase.CLOSE)
        if k >= n_ramp and np.abs(d.qvel[ids.dof_adr]).max() < cfg.settle_speed:
            break
    if len(run.hand_object_contacts()) == 0:
        return pushed, Cause.NO_CONTACT
    ref = run.rel_pose()

    # Lift: raise the mocap with a minimum-jerk profile.
    run.phase = Phase.LIFT
    run.phase_start("lift")
    p_top = d.mocap_pos[mid].copy()
    n_lift = max(1, int(round(cfg.lift_duration / cfg.control_dt)))
    heights = cfg.lift_height * min_jerk(np.arange(1, n_lift + 1) / n_lift)
    drop = cfg.drop_distance
    for k in range(n_lift):
        d.mocap_pos[mid, 2] = p_top[2] + heights[k]
        run.step(Phase.LIFT)
        if run.tick % cfg.record_every == 0 and run.moved_since(ref) > drop:
            drift[0:2] = _drift(ref, run.rel_pose())
            return pushed, Cause.DROPPED_IN_LIFT
    drift[0:2] = _drift(ref, run.rel_pose())
    lifted = cfg.lifted_fraction * cfg.lift_height
    if d.xpos[sm.object_body, 2] - z_rest < lifted or len(run.hand_object_contacts()) == 0:
        return pushed, Cause.DROPPED_IN_LIFT

    # Hold: keep still (the test hook may open the hand) and watch for a drop.
    run.phase = Phase.HOLD
    run.phase_start("hold")
    if cfg.open_at_hold:
        d.ctrl[act] = hand.open_config[ids.actuated]
    n_hold = int(round(cfg.hold_duration / cfg.control_dt))
    n_min = int(round(cfg.hold_min_duration / cfg.control_dt))
    n_rest = max(1, int(round(cfg.rest_window / cfg.control_dt)))
    rest = 0
    for k in range(n_hold):
        run.step(Phase.HOLD)
        if run.tick % cfg.record_every == 0 and run.moved_since(ref) > drop:
            break
        if cfg.hold_rest_exit:
            rest = rest + 1 if run.at_rest() else 0
            if rest >= n_rest and k + 1 >= n_min:
                break  # at rest under constant inputs: the rest of the hold cannot differ
    drift[2:4] = _drift(ref, run.rel_pose())
    if d.xpos[sm.object_body, 2] - z_rest < lifted or len(run.hand_object_contacts()) == 0:
        return pushed, Cause.DROPPED_IN_HOLD
    return pushed, None
