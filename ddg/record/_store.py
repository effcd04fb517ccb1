"""``record_scene``: one store scene → one .rrd with its blueprint (what ``ddg record`` writes).

Grasps are ranked by the stored GM rank, or by an EM checkpoint's success probability; the
selection (``all``, ``top:N``, or grasp ids) keeps that order, and rank r is the r-th kept grasp.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from ddg.data import sql_literal
from ddg.errors import ConfigError, DatasetError, DdgError, known
from ddg.record._blueprint import LayoutContext, build_blueprint, drop_empty_views, load_layout
from ddg.record._extras import (
    check_tune_methods,
    load_ranker,
    log_gm1_densities,
    log_top_tunings,
    log_why,
    ranker_input,
)
from ddg.record._files import writing_rrd
from ddg.record._ranking import log_ranking
from ddg.record._scene import FULL_MESHES, log_candidates, log_scene, scene_framing
from ddg.record._style import rank_name, view_name
from ddg.record._trial import log_trial, log_trial_keyframes

__all__ = ["APPLICATION_ID", "GraspSelection", "RecordSummary", "record_scene"]

#: Rerun application id of every ddg recording (blueprints are stored per application id).
APPLICATION_ID = "ddg"

_COLUMNS = ["grasp_id", "grasp_type", "grasp_type_name", "view_id", "likelihood", "gm_rank",
            "outcome", "cause", "rec_frames"]  # fmt: skip


@dataclasses.dataclass(frozen=True)
class GraspSelection:
    """Which grasps to record: ``all``, ``top:N`` (N ≥ 1 best-ranked) or ``ID[,ID...]``."""

    top: int | None = None
    ids: tuple[int, ...] | None = None

    @classmethod
    def parse(cls, text: str) -> GraspSelection:
        t = str(text).strip()
        if t == "all":
            return cls()
        if t.startswith("top:"):
            n = t[4:]
            if not n.isdigit() or int(n) < 1:
                raise ConfigError(f"--grasps {text!r}: top:N needs an integer N >= 1")
            return cls(top=int(n))
        try:
            ids = tuple(int(s) for s in t.split(",") if s.strip())
        except ValueError:
            ids = ()
        if not ids:
            raise ConfigError(
                f"--grasps {text!r}: expected all, top:N or comma-separated grasp ids"
            )
        return cls(ids=ids)


@dataclasses.dataclass(frozen=True)
class RecordSummary:
    """What :func:`record_scene` wrote."""

    path: Path
    scene_id: str
    ranker: str
    n_candidates: int
    n_trials: int
    n_views: int
    blueprint: str
    bytes: int
    n_tunings: int = 0
    """Tuning runs logged (``record_arrays``; ``record_scene`` logs none)."""


def _scene_ids(ds) -> list[str]:
    return ds.scenes(columns=["scene_id"]).column("scene_id").to_pylist()


def _em_scores(ds, arrays: dict, rows: list[dict], local: np.ndarray, ckpt: Path) -> np.ndarray:
    """(G,) EM success probabilities of a scene's grasps, each on its paired view's image.

    The image is the stored EM image when the store has one, else it is computed from the
    view's stored DDG depth PNG (``em_image_from_ddg``), as ``ddg train-em`` trains on.
    """
    ranker = load_ranker(ckpt, ds.info["hand"]["name"])
    views = [v.view_id for v in arrays["views"]]
    view_of = np.array([r["view_id"] for r in rows])
    types = np.array([r["grasp_type"] for r in rows])
    out = np.full(len(rows), np.nan)
    for v in np.unique(view_of):
        sel = np.flatnonzero(view_of == v)
        if int(v) not in views:
            continue  # the paired view was not kept: no image to score on
        k = views.index(int(v))
        view = ranker_input(ranker, arrays, k)
        out[sel] = ranker.score(view, arrays["traj_cam"][local[sel]], types[sel])
    return out


def _ranked(ds, arrays: dict, rows: list[dict], local: np.ndarray, em, sel: GraspSelection):
    """(kept row indices best first, (G,) scores, ranker name) of a scene's grasp rows."""
    if em is not None:
        scores = _em_scores(ds, arrays, rows, local, Path(em))
        order = np.argsort(-np.nan_to_num(scores, nan=-np.inf), kind="stable")
        ranker = f"EM {Path(em).stem}"
    else:
        order = np.argsort([r["gm_rank"] for r in rows], kind="stable")
        scores = np.array([r["likelihood"] for r in rows], np.float64)
        ranker = "GM rank"
    if sel.ids is not None:
        pos = {r["grasp_id"]: k for k, r in enumerate(rows)}
        if missing := [i for i in sel.ids if i not in pos]:
            ids = [r["grasp_id"] for r in rows]
            raise DatasetError(
                f"grasp ids {', '.join(map(str, missing))} are not in scene "
                f"{arrays['row']['scene_id']!r} (its {len(ids)} ids run "
                f"{min(ids, default=0)}..{max(ids, default=0)})"
            )
        wanted = {pos[i] for i in sel.ids}
        order = np.array([k for k in order if k in wanted], np.int64)
    elif sel.top is not None:
        order = order[: sel.top]
    return order, scores, ranker


def record_scene(
    out: str | os.PathLike,
    ds,
    scene_id: str,
    *,
    grasps: str | GraspSelection = "all",
    view_id: int | None = None,
    em: str | os.PathLike | None = None,
    layout: str | os.PathLike | dict | None = None,
    trials: bool = True,
    full: int | None = FULL_MESHES,
    densities: bool = False,
    tune: Sequence[str] = (),
    tune_em: str | os.PathLike | None = None,
    why: bool = False,
    recording_id: str | None = None,
) -> RecordSummary:
    """Write ``out`` (.rrd): scene, ranked candidates, ranking, trials, and the blueprint.

    Args:
        ds: an open :class:`ddg.data.Dataset`.
        grasps: ``"all"``, ``"top:N"`` or ``"ID,ID,..."`` (ids must be of this scene).
        view_id: the view whose cloud and depth the blueprint shows (default: the first kept
            view, the one the GM saw).
        em: an EM checkpoint to rank by instead of the stored GM rank.
        layout: a layout file or dict (default ``layouts/rerun_scene.toml``).
        trials: also log each kept grasp's stored trial recording on ``sim_time``.
        full: ranks below this are drawn in full (hand meshes, every trial frame:
            :func:`log_trial`); the rest as skeletons and key frames
            (:func:`log_trial_keyframes`). None: every rank in full.
        densities: also run GM1 on the seed view and log its query densities.
        tune: GA/SA methods ("GA1", "SA1", ...) to tune the EM's top candidate with on the
            seed view, each logged on ``iteration``; ``tune_em`` is the EM they climb
            (default ``em``, else the shipped evaluator).
        why: also log the EM's saliency of its top candidate on that grasp's paired view
            (:func:`log_why`: gradient arrows at the wrist, per-joint bars, occlusion map);
            the EM is ``em``, else the shipped evaluator.
    """
    from ddg.hands import load_hand

    out = Path(out)
    if out.suffix != ".rrd":
        raise ConfigError(f"output {out} must end in .rrd")
    sel = grasps if isinstance(grasps, GraspSelection) else GraspSelection.parse(grasps)
    check_tune_methods(tune)
    lay = layout if isinstance(layout, dict) else load_layout(layout)
    if not ds.has_scene(scene_id):
        ids = _scene_ids(ds)
        more = f" (and {len(ids) - 20} more)" if len(ids) > 20 else ""
        raise DatasetError(f"no scene {scene_id!r} in {ds.root}; scenes: {known(ids[:20])}{more}")
    arrays = ds.scene_arrays(scene_id)
    table = ds.grasps(f"scene_id = {sql_literal(scene_id)}", columns=_COLUMNS, order_by="grasp_id")
    rows = table.to_pylist()
    gid0 = int(arrays["grasp_ids"][0]) if len(arrays["grasp_ids"]) else 0
    local = np.array([r["grasp_id"] - gid0 for r in rows], np.int64)
    order, scores, ranker = _ranked(ds, arrays, rows, local, em, sel)

    views = arrays["views"]
    vids = [v.view_id for v in views]
    if view_id is None:
        view_id = vids[0] if vids else 0
    elif vids and view_id not in vids:
        raise DatasetError(
            f"view {view_id} is not kept in scene {scene_id!r}; views: {known(vids)}"
        )
    hand = load_hand(ds.info["hand"]["name"])
    scene_row = arrays["row"]
    obj_mesh = _object_mesh(scene_row)
    from ddg.geometry import pose_to_matrix

    T_world_object = pose_to_matrix(np.asarray(scene_row["position"]),
                                    np.asarray(scene_row["quat_wxyz"]))  # fmt: skip
    n = len(order)
    eye, look, crop = scene_framing(obj_mesh, T_world_object, views, arrays["clouds"], view_id)
    ctx = LayoutContext(
        trial=f"world/trials/{rank_name(0, n)}",
        view=f"world/cameras/{view_name(view_id)}",
        cloud=f"world/clouds/{view_name(view_id)}",
        eye=eye,
        look=look,
        ranker="em" if em is not None else "gm",
    )
    has_trials = trials and any(rows[k]["rec_frames"] for k in order)
    shown = drop_empty_views(lay, tuning=bool(tune), trials=has_trials, gm_beside=em is not None,
                             why=why)  # fmt: skip
    blueprint = build_blueprint(shown, ctx)

    out.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or f"ddg-{scene_id}")
    with writing_rrd(rec, out):
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        rec.send_recording_name(f"{scene_id} ({ranker})")
        log_scene(rec, object_mesh=obj_mesh, T_world_object=T_world_object, views=views,
                  depth=arrays["depth"], clouds=arrays["clouds"],
                  crop=crop)  # fmt: skip
        kept = [rows[k] for k in order]
        extra = {c: [r[c] for r in kept] for c in ("grasp_id", "grasp_type_name", "gm_rank",
                                                   "likelihood", "outcome", "view_id")}  # fmt: skip
        log_candidates(rec, hand, np.asarray(arrays["traj_world"])[local[order]], scores[order],
                       extra=extra, full=full)  # fmt: skip
        log_ranking(rec, scores[order], name="em" if em is not None else "gm",
                    outcomes=[r["outcome"] for r in kept])  # fmt: skip
        if em is not None:  # GM1's ranking of the same grasps beside the EM's
            by_gm = sorted(kept, key=lambda r: r["gm_rank"])
            log_ranking(rec, np.array([r["likelihood"] for r in by_gm], np.float64), name="gm",
                        outcomes=[r["outcome"] for r in by_gm])  # fmt: skip
        k_seed = vids.index(view_id) if view_id in vids else None
        if densities:
            if k_seed is None or arrays["clouds"] is None:
                raise DatasetError(
                    f"scene {scene_id!r} has no stored cloud to propose densities from"
                )
            log_gm1_densities(rec, hand.name, arrays["clouds"][k_seed], views[k_seed])
        tunings = []
        if tune:
            if k_seed is None:
                raise DatasetError(f"scene {scene_id!r} has no kept view to tune on")
            from ddg.em import shipped_checkpoint

            sel_w = np.asarray(arrays["traj_world"])[local[order]]
            types = np.array([r["grasp_type"] for r in kept], np.int64)
            ckpt = tune_em or em or shipped_checkpoint()
            tunings = log_top_tunings(rec, hand, arrays, k_seed, sel_w, types, tune, ckpt)
        if why and kept:
            from ddg.em import shipped_checkpoint

            top = kept[0]
            k_why = vids.index(top["view_id"]) if top["view_id"] in vids else k_seed
            if k_why is None:
                raise DatasetError(f"scene {scene_id!r} has no kept view to explain a grasp on")
            log_why(rec, hand, arrays, k_why, np.asarray(arrays["traj_world"])[local[order[0]]],
                    int(top["grasp_type"]), em or shipped_checkpoint())  # fmt: skip
        n_trials = 0
        recordings = ds.scene_recordings(scene_id) if trials else {}
        for r, row in enumerate(kept):
            if not trials or not row["rec_frames"]:
                continue
            recording = recordings.get(row["grasp_id"])
            if recording is None:
                continue
            path = f"world/trials/{rank_name(r, n)}"
            if full is None or r < full:
                log_trial(rec, hand, recording, path, object_mesh=obj_mesh, outcome=row["outcome"],
                          cause=row["cause"])  # fmt: skip
            else:
                log_trial_keyframes(rec, hand, recording, path, outcome=row["outcome"],
                                    cause=row["cause"])  # fmt: skip
            n_trials += 1
    return RecordSummary(out, scene_id, ranker, n, n_trials, len(views), lay["name"],
                         out.stat().st_size, n_tunings=len(tunings))  # fmt: skip


def _object_mesh(row: dict):
    """The object's mesh in its scaled object frame, None for a non-library object."""
    from ddg.objects import make_object

    try:
        mesh = make_object(row["object_id"]).mesh.copy()
    except DdgError:
        return None  # a user's mesh without a library recipe: the cloud shows the object
    mesh.apply_scale(float(row["scale"]))
    return mesh
