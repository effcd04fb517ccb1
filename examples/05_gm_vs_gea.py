"""05 — GM1 alone against GM1 + EM (GEA) on one view: which top grasp holds?

GM1 proposes grasps from one view of a library scene; the shipped evaluator (EM-G by default)
scores every candidate on the same view. GM1 alone picks its most likely grasp (the paper's
variant V1); GEA picks the candidate the evaluator rates most likely to succeed. Both picks are
run in the MuJoCo trial (precheck, approach, close, lift 1 m, hold 2 s) and their outcomes
printed.

One scene shows nothing statistically: either pick may succeed or fail here. The paper's
comparison is ``ddg eval-gea --out DIR --em GEA=ddg/em/checkpoints/emg.safetensors``, which
runs hundreds of test cases and reports success rates and McNemar tests.

Run: ``.venv/bin/python examples/05_gm_vs_gea.py [--scene mug_021-0] [--em PATH.safetensors]``
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import tyro

from ddg.capture import CapturedView, capture_scene
from ddg.em import EMGInput, load_checkpoint, make_ranker, shipped_checkpoint, to_camera_frame
from ddg.gm import GRASP_TYPES, GM1Params, default_gm1
from ddg.objects import make_object
from ddg.scene import parse_scene_id, scene_from_id
from ddg.sensing import ddg_depth_png, em_image_from_ddg
from ddg.sim import simulate


def ranker_view(ranker, v: CapturedView):
    """What the ranker reads of a view: the cloud and camera (EM-G) or the EM image (EM1-EM3,
    made from the view's DDG depth PNG as they were trained)."""
    if ranker.view_input == "cloud":
        return EMGInput(v.cloud.points, v.view.T_world_cam, v.view.intrinsics)
    return em_image_from_ddg(ddg_depth_png(v.frame), v.view.intrinsics)


def main(
    scene: str = "mug_021-0",
    view: int = 0,
    em: Path | None = None,
    per_type: int = 10,
    n_candidates: int = GM1Params.n_candidates,
    steps: int = GM1Params.n_steps,
    seed: int = 0,
) -> None:
    """Pick the top grasp by GM1 likelihood (V1) and by the EM (GEA); simulate both.

    Args:
        scene: Library scene id OBJECT-SEED (default: the first scene of the bundled demo store).
        view: Which of the 20 views GM1 and the EM see (0: the generating view I0).
        em: EM checkpoint (.safetensors); default: the shipped EM-G.
        per_type: GM1 candidates kept per grasp type (the paper's 10: about 100 candidates).
        n_candidates: Initial candidates per grasp model (GM1's 200; fewer is faster).
        steps: Hill-climbing steps of GM1's search (GM1's 50; fewer is faster).
        seed: Seed of GM1's search.
    """
    # Learned from the shipped demonstrations once (about 10 s), then read from the disk cache.
    gm = default_gm1("dlr2", GM1Params(n_candidates=n_candidates, n_steps=steps))  # cached
    model, config, _ = load_checkpoint(em or shipped_checkpoint(), hand="dlr2")
    ranker = make_ranker(model, config)

    s = scene_from_id(scene)
    v = capture_scene(s, make_object(parse_scene_id(scene)[0])).view(view)
    props = gm.propose(v.cloud.points, v.view.position, seed, per_type=per_type)
    # The EM scores grasps in the camera frame of the view it sees.
    w_cam = to_camera_frame(props.waypoints, v.view.T_world_cam)
    em_order, p_success = ranker.rank(ranker_view(ranker, v), w_cam, props.grasp_type)
    em_rank = np.argsort(em_order)
    print(f"{scene} view {v.view_id}: {len(props)} GM1 candidates scored by "
          f"{config.arch.upper()} (mean predicted success {p_success.mean():.2f})\n")  # fmt: skip

    picks = {"V1 (GM1)": int(props.best(1)[0]), "GEA (GM1+EM)": int(em_order[0])}
    outcomes = {}
    print(f"{'variant':<13} {'GM rank':>7} {'EM rank':>7}  {'grasp type':<14} "
          f"{'log-lik.':>8} {'EM p':>5}  outcome")  # fmt: skip
    for name, i in picks.items():
        if i not in outcomes:  # both orders may pick the same grasp: one trial
            outcomes[i] = simulate(s, props.waypoints[i], grasp_type=int(props.grasp_type[i]))
        r = outcomes[i]
        outcome = r.outcome + (f" ({r.cause})" if r.cause else "")
        print(f"{name:<13} {props.rank[i]:>7} {em_rank[i]:>7}  "
              f"{GRASP_TYPES[props.grasp_type[i]]:<14} {props.likelihood[i]:>8.2f} "
              f"{p_success[i]:>5.2f}  {outcome}")  # fmt: skip
    if len(outcomes) == 1:
        print("\nBoth orders pick the same grasp on this view.")


if __name__ == "__main__":
    tyro.cli(main)
