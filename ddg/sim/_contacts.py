"""The contacts of a recorded trial: hand–object force and contact count per finger, and
hand–table contacts rebuilt from the recorded poses (or from a replayed table precheck).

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
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ddg.errors import SimError
from ddg.sim._config import Phase, TrialConfig
from ddg.sim._path import dense_path_parameters, interpolate_path
from ddg.sim._recipe import resolve_target
from ddg.sim._recording import RecordingBuilder, TrialRecording
from ddg.sim._trial import _approach_ticks

__all__ = [
    "OTHER",
    "FingerContacts",
    "PrecheckSweep",
    "TableContacts",
    "finger_contacts",
    "finger_of_links",
    "frame_finger_table",
    "precheck_sweep",
    "table_contacts",
]

OTHER = "other"
"""Finger name of a contact whose link index is not one of the hand's links."""

_DEFAULT = TrialConfig()


def _check(rec: TrialRecording) -> None:
    """A recording to read: a TrialRecording with frames (here and in ``_timeline``)."""
    if not isinstance(rec, TrialRecording):
        raise SimError(f"expected a TrialRecording; got {type(rec).__name__}")
    if rec.n_frames == 0:
        raise SimError("the recording has no frames; expected at least one")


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
