"""Putting a hand into an MjSpec: its subtree, a free joint, actuators, couplings, mocap weld."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ddg.errors import HandError, known

if TYPE_CHECKING:
    from ddg.hands._hand import Hand
    from ddg.hands._spec import HandSpec

__all__ = ["MODEL_PREFIX", "WELD_SOLREF", "HandHandles", "HandIds", "attach", "build_hand_into"]

#: Name prefix of the hand's elements in ``Hand.model`` (the same as ``attach``'s default).
MODEL_PREFIX = "hand/"
#: Weld solref (time constant s, damping ratio): tight tracking yet soft when the hand is blocked.
WELD_SOLREF = (0.01, 1.0)


_GLOBALS = tuple(
    f"nuser_{k}" for k in ("actuator", "body", "cam", "geom", "jnt", "sensor", "site", "tendon")
) + ("nuserdata", "njmax", "nconmax", "nemax", "nstack", "memory")
_OPTIONS = tuple(a for a in dir(mujoco.MjSpec().option) if not a.startswith("_"))


def _subtree_bodies(body) -> list:
    out = [body]
    for child in body.bodies:
        out.extend(_subtree_bodies(child))
    return out


def load_hand_subtree(spec: HandSpec) -> tuple[mujoco.MjSpec, object]:
    """The spec's MJCF as an MjSpec, trimmed to what ddg drives, and its root body.

    Actuators, sensors, tendons and keyframes are removed (ddg adds its own actuators and
    couplings); the root body's own joints are removed and its pose reset to identity so that the
    waypoint pose is the root frame.
    """
    try:
        child = mujoco.MjSpec.from_file(str(spec.mjcf))
    except Exception as exc:  # MuJoCo raises ValueError with its parser message
        raise HandError(f"{spec.source}: cannot load MJCF {str(spec.mjcf)!r}: {exc}") from exc
    # Absolute mesh paths survive attaching into a spec with another meshdir.
    meshdir = Path(child.modelfiledir or spec.mjcf.parent) / (child.meshdir or "")
    for mesh in child.meshes:
        if mesh.file and not Path(mesh.file).is_absolute():
            mesh.file = str((meshdir / mesh.file).resolve())
    child.meshdir = ""
    for group in (child.actuators, child.sensors, child.tendons, child.keys, child.equalities):
        for el in list(group):
            child.delete(el)
    root = child.body(spec.root)
    if root is None:
        names = [b.name for b in child.bodies if b.name]
        raise HandError(
            f"{spec.source}: root body {spec.root!r} not in {spec.mjcf.name}; known: {known(names)}"
        )
    for j in list(root.joints):
        child.delete(j)
    root.pos = [0.0, 0.0, 0.0]
    root.quat = [1.0, 0.0, 0.0, 0.0]
    root.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT

    bodies = _subtree_bodies(root)
    body_names = {b.name for b in bodies}
    joint_names = {j.name: j for b in bodies for j in b.joints}
    missing = [j for j in spec.joints if j not in joint_names]
    if missing:
        raise HandError(
            f"{spec.source}: joint(s) {', '.join(map(repr, missing))} not found under body "
            f"{spec.root!r} in {spec.mjcf.name}; known: {known(joint_names)}"
        )
    unlisted = sorted(set(joint_names) - set(spec.joints))
    if unlisted:
        raise HandError(
            f"{spec.source}: joint(s) {', '.join(unlisted)} under {spec.root!r} are not listed in "
            "joints; every joint of the hand must have a place in the waypoint vector"
        )
    for name in spec.joints:
        if joint_names[name].type != mujoco.mjtJoint.mjJNT_HINGE:
            raise HandError(f"{spec.source}: joint {name!r} is not a hinge; ddg supports hinges")
    links = [spec.palm, *(b for v in spec.fingers.values() for b in v)]
    bad = [b for b in links if b not in body_names]
    if bad:
        raise HandError(
            f"{spec.source}: link body/bodies {', '.join(map(repr, bad))} not found under "
            f"{spec.root!r}; known: {known(body_names)}"
        )
    for name, (lo, hi) in spec.limits.items():
        joint_names[name].range = [lo, hi]
        joint_names[name].limited = mujoco.mjtLimited.mjLIMITED_TRUE
    for j in joint_names.values():
        for key, value in spec.dynamics.items():
            cur = getattr(j, key)
            setattr(j, key, [value, *cur[1:]] if np.ndim(cur) else value)
    return child, root


def build_hand_into(scene: mujoco.MjSpec, hand: Hand, prefix: str) -> object:
    """Attach the hand (free root, actuators, couplings) to ``scene``; returns the new root body."""
    spec = hand.spec
    child, root = load_hand_subtree(spec)
    # Global options of the source file (iterations, nuser_*) are the scene's business.
    for name in _GLOBALS:
        setattr(child, name, getattr(scene, name))
    for name in _OPTIONS:
        setattr(child.option, name, getattr(scene.option, name))
    frame = scene.worldbody.add_frame()
    body = frame.attach_body(root, prefix, "")
    body.add_freejoint(name=f"{prefix}root")
    for b in _subtree_bodies(body):
        b.gravcomp = 1.0  # the mocap weld carries the hand; gravity only loads the fingers' motors
    lo, hi = hand.lower, hand.upper
    for name in spec.actuators.joints:
        i = hand.joint_index(name)
        act = scene.add_actuator(
            name=f"{prefix}{name}", target=f"{prefix}{name}", trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.set_to_position(kp=spec.actuators.kp)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [lo[i], hi[i]]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = list(spec.actuators.forcerange)
    actuated = set(spec.actuators.joints)
    for c in spec.coupling:
        if c.joint in actuated:
            continue  # driven by its own actuator; the coupling only shapes targets
        eq = scene.add_equality(
            name=f"{prefix}couple/{c.joint}",
            type=mujoco.mjtEq.mjEQ_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            name1=f"{prefix}{c.joint}",
            name2=f"{prefix}{c.follows}",
        )
        eq.data = [c.offset, c.ratio, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
    return body


@dataclass(frozen=True)
class HandIds:
    """Indices of an attached hand in a compiled model (see :meth:`HandHandles.ids`).

    ``qpos_adr``/``dof_adr`` (D,) follow the waypoint joint order; ``actuator_ids`` (A,) drive
    joints ``actuated`` (A,) (indices into the D joints); ``link_body_ids`` (L,) follow
    ``Hand.links`` and ``link_geom_ids[l]`` lists the geoms of link l.
    """

    mocap_id: int
    mocap_body_id: int
    root_body_id: int
    free_qpos_adr: int
    free_dof_adr: int
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    actuator_ids: np.ndarray
    actuated: np.ndarray
    link_body_ids: np.ndarray
    link_geom_ids: tuple[np.ndarray, ...]
    geom_ids: np.ndarray

    def set_wrist_target(self, data: mujoco.MjData, pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        """Move the mocap target of the wrist: pos (3,) m, quat_wxyz (4,) in the world frame."""
        data.mocap_pos[self.mocap_id] = pos
        data.mocap_quat[self.mocap_id] = quat_wxyz

    def set_joint_targets(self, data: mujoco.MjData, q_target: np.ndarray) -> None:
        """Position-actuator controls from joint targets q_target (D,) rad (ctrl = target)."""
        data.ctrl[self.actuator_ids] = np.asarray(q_target, dtype=float)[self.actuated]

    def set_state(self, data: mujoco.MjData, waypoint: np.ndarray) -> None:
        """Teleport hand and mocap target to waypoint (7+D,), zero its velocities and aim the
        actuators at its joints. Call ``mujoco.mj_forward`` afterwards."""
        w = np.asarray(waypoint, dtype=float)
        data.qpos[self.free_qpos_adr : self.free_qpos_adr + 7] = w[:7]
        data.qpos[self.qpos_adr] = w[7:]
        data.qvel[self.free_dof_adr : self.free_dof_adr + 6] = 0.0
        data.qvel[self.dof_adr] = 0.0
        self.set_wrist_target(data, w[:3], w[3:7])
        self.set_joint_targets(data, w[7:])

    def joint_positions(self, data: mujoco.MjData) -> np.ndarray:
        """Current joint angles (D,) rad in waypoint order."""
        return data.qpos[self.qpos_adr].copy()

    def wrist_pose(self, data: mujoco.MjData) -> np.ndarray:
        """Current wrist pose (7,): position m and wxyz quaternion of the root body in world."""
        return data.qpos[self.free_qpos_adr : self.free_qpos_adr + 7].copy()


@dataclass(frozen=True)
class HandHandles:
    """Names of what :func:`attach` added to a scene spec; resolve them with :meth:`ids`."""

    prefix: str
    mocap_body: str
    root_body: str
    free_joint: str
    weld: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    actuated: tuple[int, ...]
    links: tuple[str, ...]

    def ids(self, model: mujoco.MjModel) -> HandIds:
        """Resolve the names in a model compiled from the scene spec."""

        def oid(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise HandError(f"{name!r} not found in the compiled model; was it attached?")
            return i

        body = mujoco.mjtObj.mjOBJ_BODY
        jnt = [oid(mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joints]
        free = oid(mujoco.mjtObj.mjOBJ_JOINT, self.free_joint)
        mocap_body = oid(body, self.mocap_body)
        root = oid(body, self.root_body)
        links = np.array([oid(body, n) for n in self.links], dtype=int)
        in_hand = np.zeros(model.nbody, dtype=bool)
        for b in range(model.nbody):
            in_hand[b] = b == root or (b > 0 and in_hand[model.body_parentid[b]])
        return HandIds(
            mocap_id=int(model.body_mocapid[mocap_body]),
            mocap_body_id=mocap_body,
            root_body_id=root,
            free_qpos_adr=int(model.jnt_qposadr[free]),
            free_dof_adr=int(model.jnt_dofadr[free]),
            qpos_adr=model.jnt_qposadr[jnt].astype(int),
            dof_adr=model.jnt_dofadr[jnt].astype(int),
            actuator_ids=np.array(
                [oid(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in self.actuators], dtype=int
            ),
            actuated=np.array(self.actuated, dtype=int),
            link_body_ids=links,
            link_geom_ids=tuple(np.flatnonzero(model.geom_bodyid == b) for b in links),
            geom_ids=np.flatnonzero(in_hand[model.geom_bodyid]),
        )


def attach(hand: Hand, spec: mujoco.MjSpec, prefix: str = "hand/") -> HandHandles:
    """Add ``hand`` to a scene spec: a mocap body, the hand welded to it, position actuators.

    Adds body ``f"{prefix}mocap"`` (mocap), the hand's root body ``prefix + root`` with free joint
    ``f"{prefix}root"``, a weld ``f"{prefix}weld"`` (solref WELD_SOLREF) holding the root frame on
    the mocap frame, one position actuator per actuated joint (``prefix + joint``, ctrl = target
    in rad, clamped to the joint range; kp and force range from the spec), and joint equalities for
    coupled joints without an actuator. Hand bodies have gravity compensation. Drive the hand
    through ``data.mocap_pos/quat`` and ``data.ctrl`` via :meth:`HandHandles.ids`.
    """
    names = {b.name for b in spec.bodies}
    if f"{prefix}mocap" in names or f"{prefix}{hand.spec.root}" in names:
        raise HandError(f"prefix {prefix!r} is already used in this spec; pick another prefix")
    mocap = spec.worldbody.add_body(name=f"{prefix}mocap", mocap=True)
    root = build_hand_into(spec, hand, prefix)
    weld = spec.add_equality(
        name=f"{prefix}weld",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=mocap.name,
        name2=root.name,
    )
    # Identity relative pose (a zero quaternion would mean "the pose at qpos0").
    weld.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0]
    weld.solref = list(WELD_SOLREF)
    act = hand.spec.actuators.joints
    return HandHandles(
        prefix=prefix,
        mocap_body=mocap.name,
        root_body=root.name,
        free_joint=f"{prefix}root",
        weld=weld.name,
        joints=tuple(prefix + j for j in hand.joint_names),
        actuators=tuple(prefix + j for j in act),
        actuated=tuple(hand.joint_index(j) for j in act),
        links=tuple(prefix + b for b in hand.links),
    )
