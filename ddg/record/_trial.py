"""Time-varying layers: a simulated trial on ``sim_time``, GA/SA iterates on ``iteration``.

Hand link meshes are logged once (static, link frame); only their Transform3D moves, sent with
``rr.send_columns`` (one call per entity, not one per frame). Entity paths of a trial at
``root`` (e.g. ``world/trials/rank_03``)::

    <root>/hand/<link>     Mesh3D (static) + Transform3D T_world_link on sim_time
    <root>/object          Mesh3D (static, object frame) + Transform3D on sim_time
    <root>/contacts        Points3D on sim_time (a frame's contacts; none → cleared)
    <root>/forces          Arrows3D on sim_time, along the normal, length ∝ force
    <root>/events          TextLog: phase changes, then the outcome (WARN when not a success)

A tuning run at ``world/tune/<method>``: ``hand/<link>`` on ``iteration``, ``final/<link>``
the tuned grasp (static); its EM score per iteration as a static BarChart at
``tune/<method>/score``.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import rerun as rr
import trimesh

from ddg.errors import ConfigError
from ddg.geometry import matrix_to_quat
from ddg.record._scene import mesh3d
from ddg.record._style import OUTCOME_COLORS
from ddg.sim import PHASES

__all__ = [
    "ITERATION",
    "SIM_TIME",
    "key_frames",
    "log_hand_static",
    "log_trial",
    "log_trial_keyframes",
    "log_trial_per_frame",
    "log_tuning",
]

SIM_TIME = "sim_time"
ITERATION = "iteration"


@cache
def _links(hand) -> dict[str, trimesh.Trimesh]:
    from ddg.hands import link_meshes

    return link_meshes(hand, "visual")


def log_hand_static(rec: rr.RecordingStream, hand, root: str, color=None) -> None:
    """Log each of ``hand.links``' meshes once at ``<root>/<link>`` in its link frame."""
    for name, mesh in _links(hand).items():
        if len(mesh.faces):
            rec.log(f"{root}/{name}", mesh3d(mesh, color=color), static=True)


def _xyzw(R: np.ndarray) -> np.ndarray:
    return matrix_to_quat(R)[..., [1, 2, 3, 0]].astype(np.float32)


def _send_link_poses(rec, hand, waypoints: np.ndarray, root: str, index: rr.TimeColumn) -> None:
    from ddg.hands import fk

    T = fk(hand, waypoints)  # (F, L, 4, 4)
    q = _xyzw(T[..., :3, :3])
    for li, name in enumerate(hand.links):
        rr.send_columns(
            f"{root}/{name}",
            indexes=[index],
            columns=rr.Transform3D.columns(translation=T[:, li, :3, 3], quaternion=q[:, li]),
            recording=rec,
        )


def _pose_columns(pose: np.ndarray):
    p = np.asarray(pose, np.float32)
    return rr.Transform3D.columns(translation=p[:, :3], quaternion=p[:, [4, 5, 6, 3]])


def _events(recording, outcome: str | None, cause: str | None):
    """(times, texts, levels) of phase changes and the final outcome."""
    ph = np.asarray(recording.phase)
    change = np.flatnonzero(np.r_[True, ph[1:] != ph[:-1]]) if len(ph) else np.zeros(0, int)
    t = [float(recording.time[i]) for i in change]
    text = [f"phase: {PHASES[int(ph[i])]}" for i in change]
    level = ["DEBUG"] * len(change)
    if outcome is not None:
        t.append(float(recording.time[-1]) if len(ph) else 0.0)
        text.append(f"outcome: {outcome}" + (f" ({cause})" if cause else ""))
        level.append("INFO" if outcome == "success" else "WARN")
    return np.asarray(t, np.float64), text, level


def _check(hand, recording) -> np.ndarray:
    if recording.joints.shape[1] != hand.n_joints:
        raise ConfigError(f"recording has {recording.joints.shape[1]} joints; hand "
                          f"{hand.name!r} has {hand.n_joints}")  # fmt: skip
    return np.concatenate([recording.wrist, recording.joints], axis=1).astype(np.float64)


def log_trial(
    rec: rr.RecordingStream,
    hand,
    recording,
    root: str,
    *,
    object_mesh: trimesh.Trimesh | None = None,
    outcome: str | None = None,
    cause: str | None = None,
    force_scale: float = 0.01,
) -> None:
    """Log one :class:`ddg.sim.TrialRecording` (F frames) column-wise on ``sim_time`` (s).

    Args:
        object_mesh: the object in its (scaled) object frame, m; None logs only its pose.
        outcome, cause: the trial's result, logged as a TextLog at the last frame.
        force_scale: arrow length per newton of normal force, m/N.
    """
    w = _check(hand, recording)
    log_hand_static(rec, hand, f"{root}/hand", color=OUTCOME_COLORS.get(outcome))
    if object_mesh is not None:
        rec.log(f"{root}/object", mesh3d(object_mesh, color=(120, 160, 220, 255)), static=True)
    if recording.n_frames == 0:
        return
    index = rr.TimeColumn(SIM_TIME, duration=np.asarray(recording.time, np.float64))
    _send_link_poses(rec, hand, w, f"{root}/hand", index)
    rr.send_columns(f"{root}/object", indexes=[index],
                    columns=_pose_columns(recording.object_pose), recording=rec)  # fmt: skip
    counts = np.diff(np.asarray(recording.contact_offsets, np.int64))
    pos = np.asarray(recording.contact_pos, np.float32)
    vec = np.asarray(recording.contact_normal, np.float32) * (
        np.asarray(recording.contact_force, np.float32)[:, None] * force_scale
    )
    rr.send_columns(f"{root}/contacts", indexes=[index],
                    columns=rr.Points3D.columns(positions=pos).partition(counts),
                    recording=rec)  # fmt: skip
    rr.send_columns(f"{root}/forces", indexes=[index],
                    columns=rr.Arrows3D.columns(origins=pos, vectors=vec).partition(counts),
                    recording=rec)  # fmt: skip
    rec.log(f"{root}/contacts", rr.Points3D.from_fields(radii=0.003, colors=(255, 220, 0)),
            static=True)  # fmt: skip
    rec.log(f"{root}/forces", rr.Arrows3D.from_fields(radii=0.001, colors=(255, 80, 0)),
            static=True)  # fmt: skip
    t, text, level = _events(recording, outcome, cause)
    rr.send_columns(f"{root}/events", indexes=[rr.TimeColumn(SIM_TIME, duration=t)],
                    columns=rr.TextLog.columns(text=text, level=level), recording=rec)  # fmt: skip


def key_frames(recording) -> np.ndarray:
    """Frame indices where a trial's phase changes, and its last frame."""
    ph = np.asarray(recording.phase)
    if not len(ph):
        return np.zeros(0, np.int64)
    change = np.flatnonzero(np.r_[True, ph[1:] != ph[:-1]])
    return np.unique(np.r_[change, len(ph) - 1]).astype(np.int64)


def log_trial_keyframes(
    rec: rr.RecordingStream,
    hand,
    recording,
    root: str,
    *,
    outcome: str | None = None,
    cause: str | None = None,
) -> None:
    """A trial's compact form: at each phase change and the last frame (:func:`key_frames`,
    on ``sim_time``), the hand as a skeleton glyph in the outcome's colour, the object's
    position as a point and that frame's contacts, then the same events as :func:`log_trial`.
    About 1/30 of a full trial's bytes (no meshes, no per-frame poses), so a recording can hold
    every trial of a scene (issue #18); :func:`log_trial` keeps the full motion.

    Entity paths: ``<root>/skeleton`` (LineStrips3D), ``<root>/object`` (Points3D),
    ``<root>/contacts`` (Points3D), ``<root>/events`` (TextLog).
    """
    from ddg.hands import skeleton_segments

    w = _check(hand, recording)
    frames = key_frames(recording)
    if not len(frames):
        return
    index = rr.TimeColumn(SIM_TIME, duration=np.asarray(recording.time, np.float64)[frames])
    bones = skeleton_segments(hand, w[frames]).astype(np.float32)  # (K, S, 2, 3)
    color = OUTCOME_COLORS.get(outcome)
    rr.send_columns(f"{root}/skeleton", indexes=[index],
                    columns=rr.LineStrips3D.columns(strips=list(bones.reshape(-1, 2, 3)))
                    .partition(np.full(len(frames), bones.shape[1])),
                    recording=rec)  # fmt: skip
    rec.log(f"{root}/skeleton", rr.LineStrips3D.from_fields(radii=0.0012, colors=color),
            static=True)  # fmt: skip
    obj = np.asarray(recording.object_pose, np.float32)[frames, :3]
    rr.send_columns(f"{root}/object", indexes=[index],
                    columns=rr.Points3D.columns(positions=obj), recording=rec)  # fmt: skip
    rec.log(f"{root}/object", rr.Points3D.from_fields(radii=0.008, colors=(120, 160, 220, 255)),
            static=True)  # fmt: skip
    off = np.asarray(recording.contact_offsets, np.int64)
    pos = [np.asarray(recording.contact_pos[off[f] : off[f + 1]], np.float32) for f in frames]
    rr.send_columns(f"{root}/contacts", indexes=[index],
                    columns=rr.Points3D.columns(positions=np.concatenate(pos).reshape(-1, 3))
                    .partition([len(p) for p in pos]), recording=rec)  # fmt: skip
    rec.log(f"{root}/contacts", rr.Points3D.from_fields(radii=0.003, colors=(255, 220, 0)),
            static=True)  # fmt: skip
    t, text, level = _events(recording, outcome, cause)
    rr.send_columns(f"{root}/events", indexes=[rr.TimeColumn(SIM_TIME, duration=t)],
                    columns=rr.TextLog.columns(text=text, level=level), recording=rec)  # fmt: skip


def log_trial_per_frame(
    rec: rr.RecordingStream,
    hand,
    recording,
    root: str,
    *,
    object_mesh: trimesh.Trimesh | None = None,
    outcome: str | None = None,
    cause: str | None = None,
    force_scale: float = 0.01,
) -> None:
    """The same content as :func:`log_trial`, one ``rec.log`` per entity and frame (the
    row-wise baseline that ``benchmarks/bench_record.py`` compares against)."""
    from ddg.hands import fk

    w = _check(hand, recording)
    log_hand_static(rec, hand, f"{root}/hand", color=OUTCOME_COLORS.get(outcome))
    if object_mesh is not None:
        rec.log(f"{root}/object", mesh3d(object_mesh, color=(120, 160, 220, 255)), static=True)
    T = fk(hand, w)
    q = _xyzw(T[..., :3, :3])
    op = np.asarray(recording.object_pose, np.float32)
    for i in range(recording.n_frames):
        rec.set_time(SIM_TIME, duration=float(recording.time[i]))
        for li, name in enumerate(hand.links):
            rec.log(f"{root}/hand/{name}", rr.Transform3D(
                translation=T[i, li, :3, 3], quaternion=rr.Quaternion(xyzw=q[i, li])))  # fmt: skip
        rec.log(f"{root}/object", rr.Transform3D(translation=op[i, :3],
                quaternion=rr.Quaternion(xyzw=op[i, [4, 5, 6, 3]])))  # fmt: skip
        c = recording.contacts(i)
        rec.log(f"{root}/contacts", rr.Points3D(c["pos"], radii=0.003, colors=(255, 220, 0)))
        rec.log(f"{root}/forces", rr.Arrows3D(origins=c["pos"], radii=0.001, colors=(255, 80, 0),
                vectors=c["normal"] * (c["force"][:, None] * force_scale)))  # fmt: skip
    for t, text, level in zip(*_events(recording, outcome, cause), strict=True):
        rec.set_time(SIM_TIME, duration=t)
        rec.log(f"{root}/events", rr.TextLog(text, level=level))
    rec.reset_time()


def log_tuning(
    rec: rr.RecordingStream,
    hand,
    result,
    T_world_cam: np.ndarray,
    *,
    root: str | None = None,
    score_entity: str | None = None,
) -> None:
    """Log a :class:`ddg.opt.TuneResult`: the grasp (last waypoint) of each of its K+1 iterates
    as hand link poses, and its EM score, on the ``iteration`` timeline (0 = the start).

    Args:
        T_world_cam: (4, 4) the camera frame the result's waypoints are in.
        root: default ``world/tune/<method>``; score_entity: default ``tune/<method>/score``.
    """
    from ddg.data import to_frame

    path = np.asarray(result.path, np.float64)
    scores = np.asarray(result.scores, np.float64)
    if path.ndim != 3 or len(path) != len(scores):
        raise ConfigError(f"tune path must be (K+1, W, 7+D) with K+1 = {len(scores)} scores; "
                          f"got {path.shape}")  # fmt: skip
    root = root or f"world/tune/{result.method}"
    score_entity = score_entity or f"tune/{result.method}/score"
    T = np.broadcast_to(np.asarray(T_world_cam, np.float64), (len(path), 4, 4))
    world = to_frame(path, T)
    log_hand_static(rec, hand, f"{root}/hand", color=(180, 120, 220, 255))
    index = rr.TimeColumn(ITERATION, sequence=np.arange(len(path)))
    _send_link_poses(rec, hand, world[:, -1], f"{root}/hand", index)
    # the tuned grasp and the scores are static too: they show on whatever timeline is active
    _log_posed_static(rec, hand, world[-1, -1], f"{root}/final", color=(180, 120, 220, 255))
    rec.log(score_entity, rr.BarChart(scores, abscissa=np.arange(len(scores), dtype=np.float64),
            color=(180, 120, 220, 255)), static=True)  # fmt: skip


def _log_posed_static(rec, hand, waypoint: np.ndarray, root: str, color) -> None:
    """The hand's link meshes (:func:`log_hand_static`) posed at one waypoint, static."""
    from ddg.hands import fk

    log_hand_static(rec, hand, root, color=color)
    T = fk(hand, np.asarray(waypoint, np.float64)[None])[0]
    q = _xyzw(T[:, :3, :3])
    for li, name in enumerate(hand.links):
        rec.log(f"{root}/{name}", rr.Transform3D(translation=T[li, :3, 3],
                quaternion=rr.Quaternion(xyzw=q[li])), static=True)  # fmt: skip
