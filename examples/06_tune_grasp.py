"""06 — Tune one GM1 grasp against the evaluator with GA1 and SA1, then simulate it.

GM1 proposes grasps from one view of a library scene and the shipped evaluator (EM-G by
default) scores them. One candidate (by default the evaluator's top pick, as in the paper's
V12 and V15) is tuned twice with the evaluator's success probability as the objective: GA1
(gradient ascent moving all waypoint positions by the mean position gradient) and SA1 (simulated
annealing of one shared position shift, rejecting moves that hit the table). The predicted
success before and after each, and how far the grasp moved, are printed; then the untuned and
both tuned grasps run in the MuJoCo trial, and their outcomes are printed beside the predictions.

The tuners climb the evaluator's prediction, not the trial's outcome: a grasp predicted better
may still fail (one scene shows nothing statistically). ``ddg eval-gea --em GEA=PATH --tune GA1
SA1`` measures the effect over many test cases.

Run: ``.venv/bin/python examples/06_tune_grasp.py [--candidate GM_RANK] [--ga-iterations 50]``
"""

from __future__ import annotations

from pathlib import Path

import tyro

from ddg.capture import CapturedView, capture_scene
from ddg.em import (
    EMGInput,
    load_checkpoint,
    make_ranker,
    shipped_checkpoint,
    to_camera_frame,
    to_world_frame,
)
from ddg.gm import GRASP_TYPES, GM1Params, default_gm1
from ddg.hands import load_hand
from ddg.objects import make_object
from ddg.opt import (
    GAConfig,
    SAConfig,
    TableCollision,
    displacement,
    gradient_ascent,
    simulated_annealing,
)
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
    candidate: int | None = None,
    em: Path | None = None,
    ga_iterations: int = GAConfig.iterations,
    sa_iterations: int = SAConfig.iterations,
    sa_perturbations: int = SAConfig.perturbations,
    per_type: int = 10,
    n_candidates: int = GM1Params.n_candidates,
    steps: int = GM1Params.n_steps,
    seed: int = 0,
) -> None:
    """Tune one GM1 candidate with GA1 and SA1 against an EM; simulate it before and after.

    Args:
        scene: Library scene id OBJECT-SEED (default: the first scene of the bundled demo store).
        view: Which of the 20 views GM1 and the EM see (0: the generating view I0).
        candidate: GM1 rank of the grasp to tune (0 = most likely); default: the EM's top pick.
        em: EM checkpoint (.safetensors); default: the shipped EM-G.
        ga_iterations: Gradient steps of GA1 (the paper's 50).
        sa_iterations: Annealing iterations of SA1 (the paper's 5).
        sa_perturbations: Random moves scored per SA1 iteration (the paper's 20).
        per_type: GM1 candidates kept per grasp type (the paper's 10).
        n_candidates: Initial candidates per grasp model (GM1's 200; fewer is faster).
        steps: Hill-climbing steps of GM1's search (GM1's 50; fewer is faster).
        seed: Seed of GM1's search and of SA1's perturbations.
    """
    hand = load_hand("dlr2")
    # Learned from the shipped demonstrations once (about 10 s), then read from the disk cache.
    gm = default_gm1(hand.name, GM1Params(n_candidates=n_candidates, n_steps=steps))  # cached
    model, config, _ = load_checkpoint(em or shipped_checkpoint(), hand=hand)
    ranker = make_ranker(model, config)

    s = scene_from_id(scene)
    v = capture_scene(s, make_object(parse_scene_id(scene)[0])).view(view)
    T_world_cam = v.view.T_world_cam
    props = gm.propose(v.cloud.points, v.view.position, seed, per_type=per_type)
    # The EM, and so the tuners, work on camera-frame waypoints of the view it sees.
    w_cam = to_camera_frame(props.waypoints, T_world_cam)
    view_in = ranker_view(ranker, v)
    em_order, _ = ranker.rank(view_in, w_cam, props.grasp_type)
    i = int(em_order[0]) if candidate is None else int(props.best(len(props))[candidate])
    grasp_type = int(props.grasp_type[i])
    which = "the EM's top pick" if candidate is None else "chosen"
    print(f"{scene} view {v.view_id}: tuning the GM1 candidate of rank {props.rank[i]} "
          f"({GRASP_TYPES[grasp_type]}, {which}) against {config.arch.upper()}\n")  # fmt: skip

    objective = ranker.objective(view_in)
    ga = gradient_ascent(objective, w_cam[i], grasp_type, hand,
                         GAConfig(method="ga1", iterations=ga_iterations),
                         n_types=config.n_types)  # fmt: skip
    sa = simulated_annealing(objective, w_cam[i], grasp_type, hand,
                             TableCollision(hand, T_world_cam),
                             SAConfig(method="sa1", iterations=sa_iterations,
                                      perturbations=sa_perturbations),
                             rng=seed, n_types=config.n_types)  # fmt: skip

    for r in (ga, sa):
        moved = displacement(w_cam[i], r.waypoints[None])
        print(
            f"{r.method.upper()}: {r.n_iterations} iterations, predicted success "
            f"{r.start_score:.3f} -> {r.score:.3f}, wrist moved {moved.position_mm[0]:.2f} mm"
        )
    if sa.rejected_collisions:
        print(f"SA1 rejected {sa.rejected_collisions} moves that hit the table")

    print(f"\n{'grasp':<8} {'EM p':>5}  simulated outcome")
    tried = {"untuned": (w_cam[i], ga.start_score), "GA1": (ga.waypoints, ga.score),
             "SA1": (sa.waypoints, sa.score)}  # fmt: skip
    for name, (w, p_success) in tried.items():
        trial = simulate(s, to_world_frame(w, T_world_cam), grasp_type=grasp_type)
        cause = f" ({trial.cause})" if trial.cause else ""
        print(f"{name:<8} {p_success:>5.3f}  {trial.outcome}{cause}")


if __name__ == "__main__":
    tyro.cli(main)
