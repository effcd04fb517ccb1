"""A recorded trial read as a story: phases on a time line, contact force per finger, the object's
height, hand–table contacts, and the moment the failure cause became true, in words.

Everything a replay page shows is computed here from a :class:`TrialRecording` (and, for the
table, the trial's MuJoCo model); the page only draws it.

Design choices:

- Fingers, not links, are the unit of the force plots: a finger's force at a frame is the sum of
  the normal forces of all its links' contacts (``Hand.link_finger``); the palm is a "finger" of
  its own. A contact whose link index is outside ``Hand.links`` (a recording from another hand)
  goes to :data:`OTHER`, which is listed only when it occurs.
- Hand–table contacts are not part of a stored recording (the simulator records hand–object
  contacts only). They are *derived*: each frame's hand and object poses are put back into the
  trial's model (on an MjData of our own, never the cached model's shared one) and MuJoCo's
  collision detection is run; a hand geom touching or penetrating the table box counts. Such a
  contact has a position, a link and a penetration depth but no force (forces need the dynamics,
  which a pose alone does not determine).
- A ``collided_table`` trial ran no dynamics (the table precheck sweeps the hand kinematically
  along its path and stops at the first touch), so it has no recording. :func:`precheck_sweep`
  replays that sweep as a kinematic recording up to the touching pose, timed like the trial's
  approach would have been, with the table contacts of each frame.
- The cause moment re-applies the trial's own tests (``TrialConfig`` thresholds) to the recorded
  frames: the first recorded frame where the test holds. Frames are recorded every
  ``record_every`` control ticks, so the moment is exact to one frame (≈ 30 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ddg.errors import SimError, known
from ddg.sim._config import CAUSES, PHASES, Cause, Phase, TrialConfig
from ddg.sim._path import dense_path_parameters, interpolate_path
from ddg.sim._recipe import resolve_target
from ddg.sim._recording import RecordingBuilder, TrialRecording
from ddg.sim._trial import _approach_ticks

__all__ = [
    "CAUSE_TEXT",
    "OTHER",
    "OUTCOME_TEXT",
    "CauseMoment",
    "FingerContacts",
    "PhaseSpan",
    "PrecheckSweep",
    "TableContacts",
    "cause_moment",
    "explain_cause",
    "finger_contacts",
    "finger_of_links",
    "frame_finger_table",
    "object_lift",
    "phase_names",
    "phase_spans",
    "precheck_sweep",
    "table_contacts",
    "timeline_label",
    "wrist_lift",
]

OTHER = "other"
"""Finger name of a contact whose link index is not one of the hand's links."""

_DEFAULT = TrialConfig()
_D = _DEFAULT

CAUSE_TEXT: dict[str, str] = {
    Cause.COLLIDED_TABLE: (
        "The hand would hit the table: moved kinematically along its approach path, some part "
        "of it touched the table (or went below its top), so the trial stopped before any "
        "physics ran."
    ),
    Cause.NO_CONTACT: (
        "The fingers closed on nothing: when closing ended, no link of the hand touched the "
        "object, so there was nothing to lift."
    ),
    Cause.OBJECT_PUSHED: (
        "The hand shoved the object before the fingers closed (it moved more than "
        f"{100 * _D.push_threshold:.0f} cm or turned more than {np.degrees(_D.push_angle):.0f}° "
        "during the approach); the trial then failed, and a failure after such a push is "
        "blamed on the push."
    ),
    Cause.DROPPED_IN_LIFT: (
        "The object slipped out while lifting: it moved more than "
        f"{100 * _D.drop_distance:.0f} cm relative to the hand, lost all contact, or was raised "
        f"less than {100 * _D.lifted_fraction:.0f} % of the {_D.lift_height:g} m lift."
    ),
    Cause.DROPPED_IN_HOLD: (
        f"The object was lifted but slipped out during the {_D.hold_duration:g} s hold: it "
        f"moved more than {100 * _D.drop_distance:.0f} cm relative to the hand, lost all "
        f"contact, or sank below {100 * _D.lifted_fraction:.0f} % of the lift height."
    ),
    Cause.SIM_UNSTABLE: (
        "The physics blew up (NaN, a MuJoCo warning or an absurd body speed), so the trial was "
        "stopped; this says nothing about the grasp."
    ),
}
"""One sentence per failure cause (keys: :data:`CAUSES`), for people reading a replay; the
numbers are the default :class:`TrialConfig`'s."""

OUTCOME_TEXT: dict[str, str] = {
    "success": (
        f"The hand closed on the object, lifted it {_D.lift_height:g} m and held it for "
        f"{_D.hold_duration:g} s."
    ),
    "failure": "The trial ran but the object was not lifted and held.",
    "collided": "The hand's path hits the table; no physics ran.",
}
"""One sentence per outcome."""


def explain_cause(cause: str | None) -> str:
    """The sentence of :data:`CAUSE_TEXT` for ``cause`` ("" for None, i.e. a success)."""
    if cause is None:
        return ""
    if cause not in CAUSE_TEXT:
        raise SimError(f"unknown failure cause {cause!r}; known: {known(CAUSES)}")
    return CAUSE_TEXT[cause]


def _check(rec: TrialRecording) -> None:
    if not isinstance(rec, TrialRecording):
        raise SimError(f"expected a TrialRecording; got {type(rec).__name__}")
    if rec.n_frames == 0:
        raise SimError("the recording has no frames; expected at least one")


# -- phases and time -------------------------------------------------------------------------


@dataclass(frozen=True)
class PhaseSpan:
    """One phase's run of frames: ``start`` to ``stop`` (exclusive), times ``t0``–``t1`` s.

    ``t1`` is the time of the next phase's first frame (the end of this one), or of the last
    frame for the last phase.
    """

    name: str
    index: int
    start: int
    stop: int
    t0: float
    t1: float


def phase_names(rec: TrialRecording) -> tuple[str, ...]:
    """The phase name of every frame (``PHASES``; an index outside it → SimError)."""
    _check(rec)
    ph = np.asarray(rec.phase, np.int64)
    bad = (ph < 0) | (ph >= len(PHASES))
    if bad.any():
        raise SimError(
            f"recording phase {int(ph[bad][0])} at frame {int(np.flatnonzero(bad)[0])} is not "
            f"a phase index; expected 0..{len(PHASES) - 1} ({', '.join(PHASES)})"
        )
    return tuple(PHASES[int(p)] for p in ph)


def phase_spans(rec: TrialRecording) -> list[PhaseSpan]:
    """Consecutive runs of one phase, in time order (a phase may be absent: a trial that
    failed in closing has no lift or hold)."""
    names = phase_names(rec)
    ph = np.asarray(rec.phase, np.int64)
    t = np.asarray(rec.time, np.float64)
    edges = [0, *(np.flatnonzero(np.diff(ph)) + 1).tolist(), rec.n_frames]
    spans = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        t1 = float(t[b]) if b < rec.n_frames else float(t[-1])
        spans.append(PhaseSpan(names[a], int(ph[a]), a, b, float(t[a]), t1))
    return spans


def timeline_label(rec: TrialRecording, frame: int) -> str:
    """``"t = 0.84 s · phase: close (2/4) · frame 26/37"`` for one frame."""
    _check(rec)
    if not 0 <= frame < rec.n_frames:
        raise SimError(f"frame {frame} is outside the recording; expected 0..{rec.n_frames - 1}")
    name = phase_names(rec)[frame]
    i = PHASES.index(name)
    return (
        f"t = {float(rec.time[frame]):.2f} s · phase: {name} ({i + 1}/{len(PHASES)}) · "
        f"frame {frame + 1}/{rec.n_frames}"
    )


def object_lift(rec: TrialRecording) -> np.ndarray:
    """(F,) float64 the object's height above its first frame's, m."""
    _check(rec)
    z = np.asarray(rec.object_pose[:, 2], np.float64)
    return z - z[0]


def wrist_lift(rec: TrialRecording) -> np.ndarray:
    """(F,) float64 the wrist's height above its height when closing ended (the lift's start;
    the first frame's when the trial never closed), m."""
    _check(rec)
    z = np.asarray(rec.wrist[:, 2], np.float64)
    close = np.flatnonzero(np.asarray(rec.phase) == Phase.CLOSE)
    return z - z[close[-1] if len(close) else 0]


# -- fingers ---------------------------------------------------------------------------------


def finger_of_links(hand, links: np.ndarray) -> np.ndarray:
    """(C,) finger name (``Hand.link_finger``, or :data:`OTHER`) of each link index."""
    names = np.array([*hand.link_finger, OTHER], dtype=object)
    li = np.asarray(links, np.int64)
    li = np.where((li >= 0) & (li < len(hand.links)), li, len(hand.links))
    return names[li]


@dataclass(frozen=True)
class FingerContacts:
    """Per finger and frame: the summed normal force (N) and the number of contacts.

    Attributes:
        fingers: finger names, the palm first, then the hand's fingers (and :data:`OTHER` when
            a contact's link is not the hand's).
        force: (F, n_fingers) float64 summed normal force, N.
        count: (F, n_fingers) int64 contacts.
    """

    fingers: tuple[str, ...]
    force: np.ndarray
    count: np.ndarray

    @property
    def touching(self) -> np.ndarray:
        """(F, n_fingers) bool: the finger touches the object."""
        return self.count > 0


def finger_contacts(rec: TrialRecording, hand) -> FingerContacts:
    """Force and contact count per finger per frame of a recording's hand–object contacts."""
    _check(rec)
    fingers = ["palm", *hand.finger_links]
    per_contact = finger_of_links(hand, rec.contact_link)
    if (per_contact == OTHER).any():
        fingers.append(OTHER)
    col = {f: j for j, f in enumerate(fingers)}
    cols = np.array([col[f] for f in per_contact], np.int64)
    counts = np.diff(np.asarray(rec.contact_offsets, np.int64))
    rows = np.repeat(np.arange(rec.n_frames), counts)
    force = np.zeros((rec.n_frames, len(fingers)))
    count = np.zeros((rec.n_frames, len(fingers)), np.int64)
    np.add.at(force, (rows, cols), np.asarray(rec.contact_force, np.float64))
    np.add.at(count, (rows, cols), 1)
    return FingerContacts(tuple(fingers), force, count)


def frame_finger_table(rec: TrialRecording, frame: int, hand) -> list[dict]:
    """The fingers touching the object at one frame: one dict per finger with ``finger``,
    ``links`` (link names, proximal to distal), ``contacts``, ``force`` (sum, N) and ``max``
    (largest single contact, N); fingers in :func:`finger_contacts` order."""
    _check(rec)
    if not 0 <= frame < rec.n_frames:
        raise SimError(f"frame {frame} is outside the recording; expected 0..{rec.n_frames - 1}")
    ct = rec.contacts(frame)
    fingers = finger_of_links(hand, ct["link"])
    order = ["palm", *hand.finger_links, OTHER]
    rows = []
    for f in order:
        sel = fingers == f
        if not sel.any():
            continue
        li = sorted({int(v) for v in ct["link"][sel]})
        names = [hand.links[v] if 0 <= v < len(hand.links) else f"link {v}" for v in li]
        force = np.asarray(ct["force"][sel], np.float64)
        rows.append(
            {
                "finger": f,
                "links": names,
                "contacts": int(sel.sum()),
                "force": float(force.sum()),
                "max": float(force.max()),
            }
        )
    return rows


# -- table contacts --------------------------------------------------------------------------


@dataclass(frozen=True)
class TableContacts:
    """Hand–table contacts per frame, ragged like a recording's contacts (no forces).

    Attributes:
        offsets: (F+1,) int64; frame i's contacts are rows offsets[i]:offsets[i+1].
        pos: (C, 3) float64 contact points in the world, m.
        normal: (C, 3) float64 unit normals, pointing from the hand into the table.
        depth: (C,) float64 penetration depth, m (0 touching, > 0 inside the table).
        link: (C,) int64 index into ``Hand.links`` (-1 for a hand geom of no link).
        below: (F,) bool: a hand geom's centre is below the table top (the precheck's other
            test; such a pose may have no contact with the table box at all).
    """

    offsets: np.ndarray
    pos: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    link: np.ndarray
    below: np.ndarray

    @property
    def n_frames(self) -> int:
        return len(self.offsets) - 1

    def frame(self, k: int) -> dict[str, np.ndarray]:
        """One frame's contacts: pos, normal, depth, link."""
        if not 0 <= k < self.n_frames:
            raise SimError(f"frame {k} is outside the table contacts' 0..{self.n_frames - 1}")
        a, b = int(self.offsets[k]), int(self.offsets[k + 1])
        return {
            "pos": self.pos[a:b],
            "normal": self.normal[a:b],
            "depth": self.depth[a:b],
            "link": self.link[a:b],
        }

    @property
    def touching(self) -> np.ndarray:
        """(F,) bool: the hand touches (or is below) the table at the frame."""
        return (np.diff(self.offsets) > 0) | self.below

    def first(self) -> int | None:
        """The first frame where the hand touches the table, or None."""
        hit = np.flatnonzero(self.touching)
        return int(hit[0]) if len(hit) else None


def _table_hits(sm, data: mujoco.MjData):
    """Hand–table contacts of the posed ``data`` (after mj_kinematics): pos, normal, depth,
    link, below."""
    m = sm.model
    below = bool(np.any(data.geom_xpos[sm.ids.geom_ids, 2] < 0.0))
    mujoco.mj_collision(m, data)
    empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64), below)
    if data.ncon == 0:
        return empty
    g = data.contact.geom
    table, hand = sm.table_geom, sm.hand_geom_mask
    first = (g[:, 0] == table) & hand[g[:, 1]]
    second = (g[:, 1] == table) & hand[g[:, 0]]
    idx = np.flatnonzero(first | second)
    if not len(idx):
        return empty
    frame = data.contact.frame[idx, :3]
    # MuJoCo's normal points from geom1 to geom2: flip where the table is geom1.
    normal = np.where(first[idx, None], -frame, frame)
    hand_geom = np.where(first[idx], g[idx, 1], g[idx, 0])
    return (
        data.contact.pos[idx].copy(),
        normal,
        np.maximum(-data.contact.dist[idx], 0.0),
        sm.geom_link[hand_geom].astype(np.int64),
        below,
    )


def _pack_table(hits: list) -> TableContacts:
    full = [h for h in hits if len(h[2])]

    def cat(j: int, shape: tuple, dtype) -> np.ndarray:
        if not full:
            return np.zeros(shape, dtype)
        return np.concatenate([h[j] for h in full]).astype(dtype)

    return TableContacts(
        offsets=np.concatenate([[0], np.cumsum([len(h[2]) for h in hits])]).astype(np.int64),
        pos=cat(0, (0, 3), np.float64),
        normal=cat(1, (0, 3), np.float64),
        depth=cat(2, (0,), np.float64),
        link=cat(3, (0,), np.int64),
        below=np.array([h[4] for h in hits], bool),
    )


def _pose(sm, data, wrist, joints, object_pose) -> None:
    ids = sm.ids
    fq, oq = ids.free_qpos_adr, sm.object_qpos
    data.qpos[fq : fq + 7] = wrist
    data.qpos[ids.qpos_adr] = joints
    data.qpos[oq : oq + 7] = object_pose
    mujoco.mj_kinematics(sm.model, data)


def table_contacts(target, rec: TrialRecording, config: TrialConfig | None = None) -> TableContacts:
    """Hand–table contacts of every recorded frame, derived from the recorded poses.

    Args:
        target: the trial's scene (``ddg.scene.Scene``), ObjectRecipe or SimModel.
        rec: the trial's recording.
        config: the trial settings (only the timestep matters for the model; default).

    The hand's joints and the object are put where the frame has them; collision detection
    then reports the contacts the physics would have had at that pose.
    """
    _check(rec)
    sm = resolve_target(target, config or _DEFAULT)
    if rec.joints.shape[1] != len(sm.ids.qpos_adr):
        raise SimError(
            f"the recording has {rec.joints.shape[1]} joints; the model's hand "
            f"{sm.hand.name!r} has {len(sm.ids.qpos_adr)}"
        )
    data = mujoco.MjData(sm.model)
    hits = []
    for k in range(rec.n_frames):
        _pose(
            sm,
            data,
            np.asarray(rec.wrist[k], np.float64),
            np.asarray(rec.joints[k], np.float64),
            np.asarray(rec.object_pose[k], np.float64),
        )
        hits.append(_table_hits(sm, data))
    return _pack_table(hits)


@dataclass(frozen=True)
class PrecheckSweep:
    """The table precheck replayed: a kinematic recording of the hand along its approach path
    up to the first pose that touches the table (the whole path when none does).

    Attributes:
        recording: frames in phase ``approach`` at the approach's timing, the object at rest,
            no hand–object contacts (no physics ran).
        table: the hand–table contacts of each frame.
        hit_frame: the frame of the first table touch (the last frame), or None.
    """

    recording: TrialRecording
    table: TableContacts
    hit_frame: int | None


def precheck_sweep(
    target, waypoints: np.ndarray, config: TrialConfig | None = None
) -> PrecheckSweep:
    """Replay the trial's table precheck for a grasp's waypoints (W, 7 + D), world frame.

    The same dense path as the trial's precheck is swept; a frame is kept every
    ``record_every`` control ticks of the approach the trial would have run (≈ 33 Hz) and at
    the first touching pose, so it plays back like a recorded trial.
    """
    cfg = config or _DEFAULT
    sm = resolve_target(target, cfg)
    w = np.asarray(waypoints, np.float64)
    if w.ndim == 1:
        w = w[None]
    if w.ndim != 2:
        raise SimError(f"waypoints must be (W, {sm.hand.waypoint_dim}); got shape {w.shape}")
    w = sm.hand.validate_waypoints(w)
    s = dense_path_parameters(
        w, cfg.precheck_spacing, cfg.precheck_angle, cfg.precheck_joint_step, cfg.rotation_length
    )
    pos, quat, joints = interpolate_path(w, s, cfg.rotation_length)
    duration = _approach_ticks(w, cfg) * cfg.control_dt
    every = cfg.record_every * cfg.control_dt
    data = mujoco.MjData(sm.model)
    rest = sm.object_rest_pose
    builder = RecordingBuilder()
    none = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int64))
    hits, hit_frame, next_t, last_t = [], None, 0.0, None
    for k in range(len(s)):
        t = float(s[k]) * duration
        wrist = np.concatenate([pos[k], quat[k]])
        _pose(sm, data, wrist, joints[k], rest)
        h = _table_hits(sm, data)
        touch = len(h[2]) > 0 or h[4]
        if (t >= next_t - 1e-9 or touch or k == len(s) - 1) and t != last_t:
            builder.add(t, Phase.APPROACH, wrist, joints[k], rest, none)
            hits.append(h)
            next_t, last_t = t + every, t
        if touch:
            hit_frame = len(hits) - 1
            break
    rec = builder.build(sm.hand.n_joints)
    return PrecheckSweep(rec, _pack_table(hits), hit_frame)


# -- the cause moment ------------------------------------------------------------------------


@dataclass(frozen=True)
class CauseMoment:
    """When and why a trial's failure cause became true.

    Attributes:
        cause: the failure cause (``CAUSES``).
        frame: the recording frame of the moment.
        time: its time, s.
        phase: its phase name.
        reason: what the recording shows at that frame, with numbers.
        explanation: the cause's general sentence (:data:`CAUSE_TEXT`).
    """

    cause: str
    frame: int
    time: float
    phase: str
    reason: str
    explanation: str


def _rel_object(rec: TrialRecording) -> np.ndarray:
    """(F, 3) the object's position in the wrist frame, m."""
    from ddg.geometry import quat_to_matrix

    R = quat_to_matrix(np.asarray(rec.wrist[:, 3:], np.float64))
    d = np.asarray(rec.object_pose[:, :3], np.float64) - np.asarray(rec.wrist[:, :3], np.float64)
    return np.einsum("fji,fj->fi", R, d)


def _angle(q0: np.ndarray, q: np.ndarray) -> np.ndarray:
    c = np.clip(np.abs(np.asarray(q, np.float64) @ np.asarray(q0, np.float64)), 0.0, 1.0)
    return 2.0 * np.arccos(c)


def _trailing_zero_run(n_contacts: np.ndarray, lo: int, hi: int) -> int | None:
    """The first frame in [lo, hi) from which no frame up to hi has a contact, or None when
    frame hi - 1 has one."""
    seg = n_contacts[lo:hi]
    if not len(seg) or seg[-1] > 0:
        return None
    touching = np.flatnonzero(seg > 0)
    return lo + (int(touching[-1]) + 1 if len(touching) else 0)


def cause_moment(
    rec: TrialRecording,
    cause: str | None,
    config: TrialConfig | None = None,
    table: TableContacts | None = None,
) -> CauseMoment | None:
    """The frame where ``cause`` became true in ``rec``, and what happened there.

    Args:
        rec: the trial's recording (for ``collided_table``: a :func:`precheck_sweep`'s).
        cause: the trial's failure cause; None (a success) gives None.
        config: the thresholds the trial used (default :class:`TrialConfig`).
        table: hand–table contacts of ``rec`` (:func:`table_contacts`), needed only for
            ``collided_table``.

    The tests, per cause: ``object_pushed`` — the first approach frame where the object moved
    more than ``push_threshold`` or turned more than ``push_angle`` from its first pose;
    ``no_contact`` — the frame from which no link touches the object through the end of
    closing; ``dropped_in_lift`` / ``dropped_in_hold`` — in that phase, the first frame where
    the object moved more than ``drop_distance`` relative to the wrist since closing ended,
    else the frame from which contact is lost for good, else the phase's last frame (raised
    too little); ``collided_table`` — the first frame touching the table; ``sim_unstable`` —
    the last frame (the recording ends where the physics blew up).
    """
    if cause is None:
        return None
    text = explain_cause(cause)
    _check(rec)
    cfg = config or _DEFAULT
    n = rec.n_frames
    ph = np.asarray(rec.phase, np.int64)
    names = phase_names(rec)
    n_contacts = np.diff(np.asarray(rec.contact_offsets, np.int64))
    t = np.asarray(rec.time, np.float64)

    def moment(k: int, reason: str) -> CauseMoment:
        k = int(np.clip(k, 0, n - 1))
        return CauseMoment(cause, k, float(t[k]), names[k], reason, text)

    def cm(x: float) -> str:
        return f"{100 * x:.1f} cm"

    if cause == Cause.COLLIDED_TABLE:
        if table is None:
            raise SimError(
                "collided_table needs the hand–table contacts: pass table=table_contacts(...) "
                "or the table of precheck_sweep(...)"
            )
        if table.n_frames != n:
            raise SimError(f"table contacts have {table.n_frames} frames; the recording {n}")
        k = table.first()
        if k is None:
            return moment(n - 1, "no recorded frame touches the table (the touch lies between)")
        ct = table.frame(k)
        if len(ct["depth"]):
            j = int(np.argmax(ct["depth"]))
            return moment(
                k,
                f"the hand touches the table here ({len(ct['depth'])} contact(s), "
                f"{1000 * float(ct['depth'][j]):.1f} mm deep)",
            )
        return moment(k, "a part of the hand is below the table top here")

    if cause == Cause.SIM_UNSTABLE:
        return moment(n - 1, f"the physics blew up here, at t = {t[-1]:.2f} s; the trial stopped")

    if cause == Cause.OBJECT_PUSHED:
        p0, q0 = rec.object_pose[0, :3], rec.object_pose[0, 3:]
        moved = np.linalg.norm(np.asarray(rec.object_pose[:, :3] - p0, np.float64), axis=1)
        turned = _angle(q0, rec.object_pose[:, 3:])
        pre = np.flatnonzero(ph == Phase.APPROACH)
        end = int(pre[-1]) + 1 if len(pre) else 1
        end = min(end + 1, n)  # the first close frame is the approach's end state
        over = np.flatnonzero((moved[:end] > cfg.push_threshold) | (turned[:end] > cfg.push_angle))
        k = int(over[0]) if len(over) else end - 1
        return moment(
            k,
            f"the object has been pushed {cm(moved[k])} and turned "
            f"{np.degrees(turned[k]):.0f}° since the start (limits {cm(cfg.push_threshold)}, "
            f"{np.degrees(cfg.push_angle):.0f}°), before the fingers closed",
        )

    if cause == Cause.NO_CONTACT:
        close = np.flatnonzero(ph == Phase.CLOSE)
        hi = int(close[-1]) + 1 if len(close) else n
        k = _trailing_zero_run(n_contacts, 0, hi)
        if k is None:
            k = hi - 1
            return moment(k, "closing ended here; the contacts of this frame were lost after it")
        if n_contacts[:k].any():
            return moment(
                k,
                f"the last finger lets go of the object here (t = {t[k]:.2f} s) and closing ends "
                f"at t = {t[hi - 1]:.2f} s with no contact",
            )
        return moment(k, "no link of the hand touched the object at any recorded frame")

    # dropped_in_lift / dropped_in_hold
    phase = Phase.LIFT if cause == Cause.DROPPED_IN_LIFT else Phase.HOLD
    sel = np.flatnonzero(ph == phase)
    if not len(sel):
        return moment(n - 1, f"the recording has no {PHASES[phase]} frames; it ends here")
    lo, hi = int(sel[0]), int(sel[-1]) + 1
    close = np.flatnonzero(ph == Phase.CLOSE)
    ref = int(close[-1]) if len(close) else lo
    rel = _rel_object(rec)
    drift = np.linalg.norm(rel - rel[ref], axis=1)
    over = np.flatnonzero(drift[lo:hi] > cfg.drop_distance)
    if len(over):
        k = lo + int(over[0])
        return moment(
            k,
            f"the object has slid {cm(drift[k])} relative to the hand since closing "
            f"(limit {cm(cfg.drop_distance)})",
        )
    k = _trailing_zero_run(n_contacts, lo, hi)
    if k is not None:
        return moment(k, "the hand loses its last contact with the object here")
    lift = object_lift(rec)
    need = cfg.lifted_fraction * cfg.lift_height
    return moment(
        hi - 1,
        f"the {PHASES[phase]} ended with the object only {cm(lift[hi - 1])} above its start "
        f"(needs {cm(need)})",
    )
