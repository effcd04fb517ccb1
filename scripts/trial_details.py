"""Trial details against GM1's failures, chosen on validation cases only (issue #15's triage).

On the 300 test cases GM1's top-ranked grasp fails 143 times: 81 ``dropped_in_lift`` (all 14
forks, 11 of 14 spoons, 10 of 14 spatulas, 8 of 12 knives: thin tools that slip as they rise),
36 ``object_pushed``, 24 ``no_contact``, 2 ``dropped_in_hold``. Pushes and misses are the GM's
(where it puts the hand); a drop in the lift may also be the trial's: its lift is ours (the paper
says only "lifted one metre above the table"), a minimum-jerk rise of 1 m in 1.2 s whose peak
acceleration is about 4 m/s² on top of gravity, and its closing phase ends as soon as the fingers
stop moving (below 0.05 rad/s), which under the hand's 1.25 N m position actuators may leave the
grip still building up.

Variants (``TrialConfig`` fields; the paper's protocol — lift 1 m, hold 2 s, the object and
friction randomisation, the hand's actuators — unchanged), fixed before any result was seen:

* ``lift 2 s`` / ``lift 3 s``: the same 1 m rise, slower (peak acceleration 1.5 / 0.6 m/s²);
* ``settle 0.01``: the closing phase waits until the fingers move below 0.01 rad/s (within the
  same 0.5 s bound), so the grip has built up before the lift. Measured since: the bound, not
  the speed, ends the closing phase in nearly every trial (120 reference grasps: 0.499 s on
  average, the fingers still at 0.1-0.3 rad/s at its end), so this variant changes only the
  hold's rest exit (which also waits for ``settle_speed``), not the grip;
* ``relaxed wrist`` (added after the first three were measured, from looking at the drops'
  contacts: a palm pressing a mug into the table with 517 N, a box with 74 N, while the fingers
  held 10 N each): before closing, the wrist's target moves to where the wrist is, so a hand
  the object blocked on its approach stops pushing (``TrialConfig.relax_wrist``);
* ``close 1.5 s`` (added on 2026-12-25, after the finger speeds above showed that ``settle
  0.01`` never lengthened the closing): the closing phase may last up to 1.5 s instead of
  0.5 s, ending when the fingers move below 0.05 rad/s, so the grip does build up before the
  lift.

Rule: on the same val cases (val objects; the case's view and GM1's seed as ``ddg eval-gea
--split val`` draws them), GM1's top-ranked grasp runs under today's settings and each variant.
A variant is worth taking to the test cases only if it wins significantly (McNemar p < 0.05)
against today's on val. Test cases are never run here.

Result (100 val cases, 2026-12-24): today 51, lift 2 s 52 (p = 1.0), lift 3 s 53 (p = 0.5),
settle 0.01 51 (p = 1.0), relaxed wrist 49 (5 lost, 3 won, p = 0.73): none is taken to test.
Re-run on 2026-12-25 with the trials' support hull (issue #16) and the new variant, the same
100 cases: today 51, lift 2 s 51 (no case changed), lift 3 s 53 (2 won, p = 0.5), settle 0.01
51 (none changed; 1.24x the steps, all in the hold), relaxed wrist 46 (8 lost, 3 won,
p = 0.23), close 1.5 s 51 (no case changed; 1.35x the steps): none is taken to test. A grip
given up to three times as long to build up changes no outcome, so the drops are the grasps'
(fingers that do not oppose each other, or barely touch a thin tool), not the trial's lift or
closing.

    .venv/bin/python scripts/trial_details.py [--cases 100] [--workers 2] [--out out/trial_details]

Resumable: each finished case is one line of ``OUT/cases.jsonl``; a re-run skips those.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

VARIANTS = {
    "today": {},
    "lift 2 s": {"lift_duration": 2.0},
    "lift 3 s": {"lift_duration": 3.0},
    "settle 0.01": {"settle_speed": 0.01},
    "relaxed wrist": {"relax_wrist": True},
    "close 1.5 s": {"close_duration": 1.5},
}
"""Name → the TrialConfig fields it changes."""
SEED = 0
PER_TYPE = 10


def run_case(scene_id: str, have: dict | None = None) -> dict:
    """One val case: capture, GM1's proposal on the case's view, its top grasp under each
    variant (those in ``have``, name → result of an earlier run, are kept, not re-run)."""
    import numpy as np

    from ddg.capture import capture_scene
    from ddg.errors import SensingError
    from ddg.eval._gea import case_view
    from ddg.gm._pretrained import default_gm1
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id
    from ddg.sim import TrialConfig, simulate

    scene = scene_from_id(scene_id)
    cap = capture_scene(scene, make_object(parse_scene_id(scene_id)[0]))
    if not cap.views:
        return {"scene": scene_id, "skipped": "no kept view"}
    v = case_view(cap.views, SEED, scene.seed)
    try:
        props = default_gm1().propose(
            v.cloud.points, v.view.position, [SEED, scene.seed, 1], PER_TYPE
        )
    except SensingError as e:
        return {"scene": scene_id, "skipped": f"view {v.view_id}: {e}"}
    top = props.top(1)
    w, g = np.asarray(top.waypoints[0]), int(top.grasp_type[0])
    out = {"scene": scene_id, "view": v.view_id, "grasp_type": g, "variants": dict(have or {})}
    for name, change in VARIANTS.items():
        if name in out["variants"] and name != "today":
            continue
        r = simulate(scene, w, TrialConfig(**change), grasp_type=g)
        res = {"outcome": r.outcome, "cause": r.cause, "steps": r.n_steps}
        if name == "today" and have and have["today"]["cause"] != r.cause:  # same grasp?
            raise RuntimeError(f"{scene_id}: today's trial no longer gives its stored outcome")
        out["variants"][name] = res
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/trial_details"))
    a = ap.parse_args()
    from _val_cases import first_cases, load_cases, n_cases, paired, run_cases

    from ddg.data._generate import plan_scenes

    sink = a.out / "cases.jsonl"
    done = load_cases(sink)
    scenes = plan_scenes("val", 2 * a.cases + 50)
    # a case of an earlier run that lacks a variant added since runs for that variant only
    first = first_cases(done, scenes, a.cases)
    todo = [(c["scene"], (c["variants"],)) for c in first if set(VARIANTS) - set(c["variants"])]
    todo += [(s, (None,)) for s in scenes if s not in done]
    run_cases(sink, done, todo, run_case, a.workers, lambda s: s in done or n_cases(done) < a.cases)
    cases = first_cases(done, scenes, a.cases)
    ok = {n: [c["variants"][n]["outcome"] == "success" for c in cases] for n in VARIANTS}
    steps0 = sum(c["variants"]["today"]["steps"] for c in cases)
    print(f"\n{len(cases)} val cases (val objects), GM1's top-ranked grasp, seed {SEED}\n")
    print("| variant | successes | McNemar p vs today | failure causes | physics steps vs today |")
    print("| --- | ---: | ---: | --- | ---: |")
    for n in VARIANTS:
        p = "-" if n == "today" else paired(ok["today"], ok[n])
        causes = Counter(
            case["variants"][n]["cause"] for case in cases if case["variants"][n]["cause"]
        )
        why = ", ".join(f"{k} {v}" for k, v in causes.most_common())
        steps = sum(case["variants"][n]["steps"] for case in cases) / max(steps0, 1)
        print(f"| {n} | {sum(ok[n])}/{len(cases)} | {p} | {why} | {steps:.2f}× |")


if __name__ == "__main__":
    main()
