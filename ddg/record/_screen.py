"""``record_arrays``: an .rrd of exactly what a viewer shows, from the arrays it holds.

:func:`ddg.record.record_scene` reads a store scene and ranks it itself; a viewer has already
loaded the scene, ranked the candidates with the scorer the user picked, maybe tuned a grasp and
loaded a trial. This function takes those arrays directly, so the recording is what was on
screen: the scene and the shown view, the shown candidates in the current ranking (scorer name,
score, GM and EM rank per candidate), the whole ranking as a series, the tuning iterates, and the
shown trial(s). Entity paths are those of :mod:`ddg.record` (``world/trials/<name>`` for a shown
trial, ``ranking/<scorer>`` with the scorer's name made entity-safe).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from ddg.errors import ConfigError
from ddg.record._blueprint import LayoutContext, build_blueprint, drop_empty_views, load_layout
from ddg.record._extras import log_saliency
from ddg.record._files import writing_rrd
from ddg.record._ranking import log_ranking
from ddg.record._scene import log_candidates, log_scene, scene_framing
from ddg.record._store import APPLICATION_ID, RecordSummary
from ddg.record._style import view_name
from ddg.record._trial import log_trial, log_tuning

__all__ = ["ShownTrial", "ShownTuning", "ShownWhy", "entity_name", "record_arrays"]


@dataclasses.dataclass(frozen=True)
class ShownTrial:
    """A trial a viewer shows: a :class:`ddg.sim.TrialRecording` and what it is."""

    recording: object
    title: str
    """What the trial is, e.g. "grasp 1234" or "tuned GA1 of grasp 1234"."""
    outcome: str | None = None
    cause: str | None = None
    name: str = "replay"
    """Entity name under ``world/trials``."""


@dataclasses.dataclass(frozen=True)
class ShownTuning:
    """A tuning run a viewer shows: a :class:`ddg.opt.TuneResult` and its camera frame."""

    result: object
    T_world_cam: np.ndarray
    """(4, 4) the camera frame of the result's waypoints."""


@dataclasses.dataclass(frozen=True)
class ShownWhy:
    """An EM's saliency a viewer shows: ``ddg.em.grasp_saliency``'s result (camera frame of
    ``T_world_cam``), its occlusion map (None when not computed) and, for EM-G, the cloud the
    map colours (world frame)."""

    saliency: object
    occlusion: object | None
    T_world_cam: np.ndarray
    cloud_world: np.ndarray | None = None


def entity_name(text: str) -> str:
    """``text`` as one entity-path part: lower case, runs of other characters → ``_``."""
    name = re.sub(r"[^a-z0-9]+", "_", str(text).lower()).strip("_")
    return name or "scores"


def record_arrays(
    out: str | os.PathLike,
    *,
    scene_id: str,
    hand,
    T_world_object: np.ndarray,
    waypoints: np.ndarray,
    scores: np.ndarray,
    ranker: str,
    object_mesh=None,
    views: Sequence = (),
    depth: np.ndarray | None = None,
    clouds: Sequence[np.ndarray] | None = None,
    view_id: int | None = None,
    extra: Mapping[str, Sequence] | None = None,
    ranking_scores: np.ndarray | None = None,
    ranking_outcomes: Sequence[str | None] | None = None,
    tunings: Sequence[ShownTuning] = (),
    trials: Sequence[ShownTrial] = (),
    why: ShownWhy | None = None,
    layout: str | os.PathLike | dict | None = None,
    recording_id: str | None = None,
) -> RecordSummary:
    """Write ``out`` (.rrd, overwritten: pick the name with :func:`ddg.record.unused_path`).

    Args:
        hand: the :class:`ddg.hands.Hand` of the waypoints.
        T_world_object, object_mesh, views, depth, clouds: as :func:`ddg.record.log_scene`.
        view_id: the shown view; the blueprint's depth and cloud views show it.
        waypoints: (M, W, 7+D) world-frame shown candidates, best first; scores (M,) theirs.
        ranker: the scorer's name (the recording's name, the ranking entity, each candidate's
            ``scorer`` value).
        extra: per-candidate values logged with each (e.g. grasp_id, gm_rank, em_rank).
        ranking_scores, ranking_outcomes: the whole ranking in rank order (default: ``scores``
            and ``extra["outcome"]``), logged as static bars (:func:`log_ranking`).
        tunings: tuning runs, each logged on the ``iteration`` timeline.
        trials: shown trials, each at ``world/trials/<name>`` on ``sim_time``; the blueprint's
            trial view shows the first.
        why: an EM's saliency of one shown candidate (the viewer's Why tab), logged as
            :func:`ddg.record.log_why` does, with the blueprint's two saliency views.
        layout: a layout file or dict (default ``layouts/rerun_scene.toml``).
    """
    out = Path(out)
    if out.suffix != ".rrd":
        raise ConfigError(f"output {out} must end in .rrd")
    w = np.asarray(waypoints, np.float64)
    s = np.asarray(scores, np.float64).ravel()
    if w.ndim != 3 or len(w) != len(s):
        raise ConfigError(f"waypoints {w.shape} and scores {s.shape}: expected (M, W, 7+D), (M,)")
    names = [t.name for t in trials]
    if len(set(names)) != len(names):
        raise ConfigError(f"shown trials need distinct names; got {names}")
    vids = [int(v.view_id) for v in views]
    if view_id is None:
        view_id = vids[0] if vids else 0
    elif vids and int(view_id) not in vids:
        raise ConfigError(f"view {view_id} is not one of the views {vids}")
    lay = copy.deepcopy(layout) if isinstance(layout, dict) else load_layout(layout)
    if trials and "trial" in lay["view"]:
        lay["view"]["trial"]["title"] = f"Trial: {trials[0].title}"
    lay = drop_empty_views(lay, tuning=bool(tunings), trials=bool(trials), why=why is not None)
    eye, look, crop = scene_framing(object_mesh, T_world_object, views, clouds, view_id)
    ctx = LayoutContext(
        trial=f"world/trials/{trials[0].name}" if trials else LayoutContext.trial,
        view=f"world/cameras/{view_name(view_id)}",
        cloud=f"world/clouds/{view_name(view_id)}",
        eye=eye,
        look=look,
        ranker=entity_name(ranker),
    )
    values = dict(extra or {})
    values.setdefault("scorer", [ranker] * len(s))

    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or f"ddg-{scene_id}")
    with writing_rrd(rec, out):
        rec.send_blueprint(build_blueprint(lay, ctx), make_active=True, make_default=True)
        rec.send_recording_name(f"{scene_id} ({ranker})")
        log_scene(rec, object_mesh=object_mesh, T_world_object=T_world_object, views=views,
                  depth=depth, clouds=clouds, crop=crop)  # fmt: skip
        log_candidates(rec, hand, w, s, extra=values)
        full = s if ranking_scores is None else np.asarray(ranking_scores, np.float64).ravel()
        outcomes = ranking_outcomes
        if outcomes is None and ranking_scores is None and "outcome" in values:
            outcomes = list(values["outcome"])
        log_ranking(rec, full, name=entity_name(ranker), outcomes=outcomes)
        for t in tunings:
            log_tuning(rec, hand, t.result, t.T_world_cam)
        for t in trials:
            log_trial(rec, hand, t.recording, f"world/trials/{t.name}", object_mesh=object_mesh,
                      outcome=t.outcome, cause=t.cause)  # fmt: skip
        if why is not None:
            log_saliency(rec, why.saliency, why.occlusion, why.T_world_cam, why.cloud_world)
    return RecordSummary(out, scene_id, ranker, len(s), len(trials), len(views), lay["name"],
                         out.stat().st_size, n_tunings=len(tunings))  # fmt: skip
