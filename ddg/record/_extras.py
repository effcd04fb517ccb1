"""Optional layers of ``ddg record`` computed at record time: GM1's query densities for the seed
view, and GA/SA tuning of the top candidate against an EM (issue #18: both were reachable only
from library calls).

Both work on the seed view (the blueprint's ``{view}``): GM1 proposes from its stored cloud as
``ddg propose`` does, and the tuners start from the EM's top-ranked of the scene's candidates
expressed in that camera's frame, as the paper's V12-V17 do (``ddg.opt.tune_top``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr

from ddg.errors import ConfigError, DatasetError, DdgError

__all__ = [
    "check_tune_methods",
    "load_ranker",
    "log_gm1_densities",
    "log_top_tunings",
    "ranker_input",
]


def load_ranker(checkpoint: str | os.PathLike, hand_name: str, flag: str = "--em"):
    """The ranker of an EM checkpoint; one DdgError naming ``flag`` when torch is missing."""
    try:
        from ddg.em import load_checkpoint, make_ranker
    except ImportError as exc:  # torch missing
        raise DdgError(f"{flag} {checkpoint}: ddg.em cannot be imported ({exc})") from exc
    model, config, _ = load_checkpoint(Path(checkpoint), hand=hand_name)
    return make_ranker(model, config)


def ranker_input(ranker, arrays: dict, k: int):
    """What ``ranker`` reads of view row ``k`` of ``Dataset.scene_arrays``: the stored EM image
    when the store has one and the ranker reads images, else ``store_view_input`` (the EM
    image from the stored DDG depth PNG, as ``ddg train-em`` trains on, or EM-G's cloud)."""
    from ddg.em._store_source import store_view_input

    if arrays["em"] is not None and ranker.view_input == "image":
        return np.asarray(arrays["em"][k], np.float32)
    return store_view_input(ranker, arrays, k)


def log_gm1_densities(rec: rr.RecordingStream, hand_name: str, cloud, view, seed: int = 0
                      ) -> list[str]:  # fmt: skip
    """Run GM1 on the seed view's cloud and log its query densities for every grasp type at
    ``world/densities/<grasp type>/<link>``; returns the grasp types logged."""
    from ddg.gm import GRASP_TYPES
    from ddg.gm._pretrained import default_gm1
    from ddg.record._scene import log_densities

    if cloud is None or not len(cloud):
        raise DatasetError(f"view {view.view_id} has no stored cloud to propose from")
    props = default_gm1(hand_name).propose(np.asarray(cloud, np.float64), view.position, seed,
                                           per_type=1)  # fmt: skip
    names = []
    for t in sorted(set(int(k) for k in props.model_types)):
        samples = props.query_samples(t)
        if samples:
            log_densities(rec, samples, root=f"world/densities/{GRASP_TYPES[t]}")
            names.append(GRASP_TYPES[t])
    return names


def check_tune_methods(methods: Sequence[str]) -> list[str]:
    """The methods lower-cased ("ga1"), or one ConfigError naming those that are not GA1-GA3 or
    SA1-SA3 (checked before a recording is started)."""
    from ddg.opt import METHODS

    if bad := [m for m in methods if str(m).lower() not in METHODS]:
        raise ConfigError(f"--tune {', '.join(bad)}: unknown method; known: "
                          f"{', '.join(m.upper() for m in METHODS)}")  # fmt: skip
    return [str(m).lower() for m in methods]


def log_top_tunings(
    rec: rr.RecordingStream,
    hand,
    arrays: dict,
    k: int,
    traj_world: np.ndarray,
    grasp_types: np.ndarray,
    methods: Sequence[str],
    checkpoint: str | os.PathLike,
) -> list:
    """Tune the EM's top-ranked candidate with each of ``methods`` (GA1..GA3, SA1..SA3) on view
    row ``k`` of ``arrays`` (``Dataset.scene_arrays``) and log each run (``log_tuning``).

    Args:
        traj_world: (M, W, 7+D) the candidates, world frame; grasp_types (M,).
        checkpoint: the EM checkpoint whose score the tuners climb.

    Returns the :class:`ddg.opt.TuneResult` of each method.
    """
    from ddg.data import to_frame
    from ddg.opt import tune_top
    from ddg.record._trial import log_tuning

    wanted = check_tune_methods(methods)
    ranker = load_ranker(checkpoint, hand.name, flag="--tune-em")
    view = arrays["views"][k]
    view_input = ranker_input(ranker, arrays, k)
    w = np.asarray(traj_world, np.float64)
    T_cam_world = np.broadcast_to(np.linalg.inv(view.T_world_cam), (len(w), 4, 4))
    cam = to_frame(w, T_cam_world)
    results = []
    for m in wanted:
        res = tune_top(m, ranker, view_input, cam, np.asarray(grasp_types), hand,
                       T_world_cam=view.T_world_cam)  # fmt: skip
        log_tuning(rec, hand, res, view.T_world_cam)
        results.append(res)
    return results


WHY_ARROW_M = 0.08
"""Length of the saliency arrows at the wrist, m (their direction is the gradient's)."""


def log_why(rec: rr.RecordingStream, hand, arrays: dict, k: int, traj_world: np.ndarray,
            grasp_type: int, checkpoint: str | os.PathLike) -> dict:  # fmt: skip
    """The EM's saliency of one grasp on view row ``k`` of ``arrays`` (``ddg.em.grasp_saliency``
    and ``occlusion_map``): arrows at the wrist (``world/why/arrows``: green the translation that
    raises the score, orange the rotation axis), per-joint ∂p/∂q·0.1 rad (``why/joints``, a bar
    chart), the occlusion map as an image (``why/occlusion``) and, for EM-G, the view's cloud
    coloured by it (``world/why/cloud``). Returns the saliency and the map."""
    from ddg.data import to_frame
    from ddg.em import grasp_saliency, occlusion_map

    ranker = load_ranker(checkpoint, hand.name, flag="--why-em")
    view = arrays["views"][k]
    T = np.asarray(view.T_world_cam, np.float64)
    w_cam = to_frame(np.asarray(traj_world, np.float64)[None], np.linalg.inv(T)[None])[0]
    view_in = ranker_input(ranker, arrays, k)
    if ranker.view_input == "image":
        sal = grasp_saliency(ranker.objective(ranker.image_features(view_in)), w_cam, grasp_type,
                             ranker.config.n_types)  # fmt: skip
    else:
        sal = grasp_saliency(ranker.objective(view_in), w_cam, grasp_type, ranker.config.n_types)
    occ = occlusion_map(ranker, view_in, w_cam, grasp_type)
    log_saliency(rec, sal, occ, T, view_in.cloud_world)
    return {"saliency": sal, "occlusion": occ}


def log_saliency(rec: rr.RecordingStream, sal, occ, T_world_cam: np.ndarray,
                 cloud_world: np.ndarray | None = None) -> None:  # fmt: skip
    """Log a computed saliency ``sal`` (camera frame of ``T_world_cam``) and occlusion map
    ``occ`` (None: none computed) at the entities :func:`log_why` names; ``cloud_world`` is the
    cloud an EM-G map colours."""
    from ddg.record._style import diverging_rgb

    world = sal.in_world(np.asarray(T_world_cam, np.float64))
    vecs = [g / max(float(np.linalg.norm(g)), 1e-12) * WHY_ARROW_M
            for g in (world.d_translation, world.d_rotation)]  # fmt: skip
    rec.log("world/why/arrows", rr.Arrows3D(
        origins=[world.centre, world.centre], vectors=vecs,
        colors=[(40, 170, 60), (240, 140, 20)],
        labels=[f"move: Δp {np.linalg.norm(sal.d_translation) * 0.01:+.4f} per cm",
                f"turn: Δp {np.linalg.norm(sal.d_rotation) * 0.1:+.4f} per 0.1 rad"],
    ), static=True)  # fmt: skip
    rec.log("why/joints", rr.BarChart(sal.d_joints * 0.1), static=True)
    if occ is None:
        return
    scale = float(np.nanmax(np.abs(occ.drop))) if np.isfinite(occ.drop).any() else 1.0
    rec.log("why/occlusion", rr.Image(diverging_rgb(occ.drop, scale)), static=True)
    vals = occ.point_values()
    if vals is not None and cloud_world is not None:
        rec.log("world/why/cloud", rr.Points3D(cloud_world,
                colors=diverging_rgb(vals, scale), radii=0.002), static=True)  # fmt: skip
