"""A recorded trial read as a story: phases on a time line, the object's and the wrist's height,
and the moment the failure cause became true, in words.

Everything a replay page shows is computed from a :class:`TrialRecording` (and, for the table,
the trial's MuJoCo model), here and in :mod:`ddg.sim._contacts` (contact force per finger,
hand–table contacts); the page only draws it.

Design choices:

- The cause moment re-applies the trial's own tests (``TrialConfig`` thresholds) to the recorded
  frames: the first recorded frame where the test holds. Frames are recorded every
  ``record_every`` control ticks, so the moment is exact to one frame (≈ 30 ms). A
  ``collided_table`` moment needs the hand–table contacts (:func:`ddg.sim._contacts.table_contacts`
  or a :func:`ddg.sim._contacts.precheck_sweep`'s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddg.errors import SimError, known
from ddg.sim._config import CAUSES, PHASES, Cause, Phase, TrialConfig
from ddg.sim._contacts import TableContacts, _check
from ddg.sim._recording import TrialRecording

__all__ = [
    "CAUSE_TEXT",
    "OUTCOME_TEXT",
    "CauseMoment",
    "PhaseSpan",
    "cause_moment",
    "explain_cause",
    "object_lift",
    "phase_names",
    "phase_spans",
    "timeline_label",
    "wrist_lift",
]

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
