"""GM2's proposal budget, chosen on validation cases only: the old settings against cheaper ones.

GM2's full proposal (10 grasp types × 50 grasps) took 7.6 s on one core against the issue's 5 s.
Its cost is the search (every candidate's energy per step: the query densities' tree search, FK,
the penetration points) and the transfers (the contact divergence of each query kernel). The
settings below trade search width and density resolution for time; none is the paper's (its GM2
section gives no budget), all are ours (``GM2Params``).

Rule, fixed before any result was seen: on the same val cases (val objects only; the case's view
chosen as ``ddg eval-gea --split val`` chooses it), with the same seeds, each setting's top-ranked
grasp is simulated. The fastest setting whose top-grasp successes are at least the old settings'
minus 2 (and not significantly different by McNemar's test) is adopted; if none, none is. Test
cases are never run here. Result (100 cases): before 62, s1+t4 57, s1+t4+q1500 69 (McNemar
p = 0.23 against before), at 7.4, 4.8 and 4.1 median CPU-s per proposal: the last is
``GM2Params``' default since.

    .venv/bin/python scripts/gm2_budget.py [--cases 100] [--workers 2] [--out out/gm2_budget]

Resumable: each finished case is one line of ``OUT/cases.jsonl``; a re-run skips those.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

SETTINGS = {
    "before": {"survivors_per_grasp": 2.0, "transfer_sketch_kernels": 8, "query_kernels": 2500},
    "s1+t4": {"survivors_per_grasp": 1.0, "transfer_sketch_kernels": 4, "query_kernels": 2500},
    "s1+t4+q1500": {
        "survivors_per_grasp": 1.0,
        "transfer_sketch_kernels": 4,
        "query_kernels": 1500,
    },  # fmt: skip
}
"""Name → the GM2Params search-budget fields (the rest: the shipped GM2's)."""
SEED = 0
_GMS: dict = {}


def _gm2s() -> dict:
    import dataclasses

    from ddg.gm import GM2
    from ddg.gm._pretrained import default_gm2

    if not _GMS:
        base = default_gm2()
        for name, change in SETTINGS.items():
            q = dataclasses.replace(base.gm2_params, **change)
            _GMS[name] = GM2(base.models, base.proto_ids, base.prototypes, base.params, q)
    return _GMS


def run_case(scene_id: str) -> dict:
    """One val case: capture, each setting proposes on the same view and seed, top grasps
    simulated (one trial per distinct grasp)."""
    import numpy as np

    from ddg.capture import capture_scene
    from ddg.errors import SensingError
    from ddg.eval._gea import case_view
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sim import simulate

    scene = scene_from_id(scene_id)
    cap = capture_scene(scene, make_object(parse_scene_id(scene_id)[0]))
    if not cap.views:
        return {"scene": scene_id, "skipped": "no kept view"}
    v = case_view(cap.views, SEED, scene.seed)
    out = {"scene": scene_id, "view": v.view_id, "settings": {}}
    trials: dict[bytes, tuple[str, str | None]] = {}
    for name, gm in _gm2s().items():
        t = time.process_time()
        try:
            props = gm.propose(v.cloud.points, v.view.position, [SEED, scene.seed, 3], 50)
        except SensingError as e:
            out["settings"][name] = {"outcome": "no_grasp", "why": str(e)}
            continue
        cpu = time.process_time() - t
        top = props.top(1)
        w, g = np.asarray(top.waypoints[0]), int(top.grasp_type[0])
        key = w.tobytes() + bytes([g])
        if key not in trials:
            r = simulate(scene, w, grasp_type=g)
            trials[key] = (r.outcome, r.cause)
        out["settings"][name] = {"outcome": trials[key][0], "cause": trials[key][1],
                                 "cpu_s": cpu, "n": len(props)}  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/gm2_budget"))
    a = ap.parse_args()
    from _val_cases import first_cases, load_cases, n_cases, paired, run_cases

    from ddg.data._generate import plan_scenes

    sink = a.out / "cases.jsonl"
    done = load_cases(sink)
    scenes = plan_scenes("val", 2 * a.cases + 50)
    todo = [(s, ()) for s in scenes if s not in done]
    run_cases(sink, done, todo, run_case, a.workers, lambda s: n_cases(done) < a.cases)
    cases = first_cases(done, scenes, a.cases)
    ok = {n: [c["settings"][n]["outcome"] == "success" for c in cases] for n in SETTINGS}
    print(f"\n{len(cases)} val cases (val objects), GM2 top-ranked grasp, seed {SEED}\n")
    print("| setting | budget | successes | McNemar p vs before | median CPU s per proposal |")
    print("| --- | --- | ---: | ---: | ---: |")
    for n, change in SETTINGS.items():
        cpu = [case["settings"][n].get("cpu_s") for case in cases]
        cpu = statistics.median([x for x in cpu if x is not None])
        p = "-" if n == "before" else paired(ok["before"], ok[n])
        print(f"| {n} | {change} | {sum(ok[n])}/{len(cases)} | {p} | {cpu:.2f} |")


if __name__ == "__main__":
    main()
