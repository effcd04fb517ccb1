"""Candidate trial settings against today's, on the GM1 reference set: speed and outcome agreement.

Issue #16 asks for cheaper trials at the same outcomes (agreement >= 98 % on >= 500 GM1 grasps).
Each grasp of the reference set (``gm1_reference.py``) runs under today's ``TrialConfig`` and
under each candidate, one after the other on the same compiled model per timestep, so all see
the same machine load. Printed per setting: trials per CPU-second, the ratio to today's measured
in the same run, physics steps per trial, CPU-us per step, the outcome agreement (success /
failure / collided) with today's, and the successes.

The candidates are MuJoCo solver and timestep settings a trial could take without changing the
paper's protocol (lift 1 m, hold 2 s, the control rate kept near 100 Hz): a looser solver
tolerance, fewer Newton iterations, a 2.5 ms step (with a shorter rest exit of the hold), a 3 ms
step, a looser convex-collision (CCD) tolerance and fewer CCD iterations. None of those is adopted
by default; this script is the record of why (see the issue's note). Measured (2-core machine): the
2.5 ms step is 1.20× (1.25× with the shorter rest exit) but agrees with the settings before issue
#16 on 97.9 % of the 482 grasps (98.1 % with today's), below the 98 % rule; the CCD settings are
0.98–1.02× on 160 grasps (the constraint solve, not the narrow phase, is most of a step: MuJoCo's
timers give it 48 %, the narrow phase 28 %). Fewer constraint rows per contact change nothing
either (200 grasps): frictionless finger–finger contacts 1.00× (4 % cheaper steps, 4 % more of
them; 98.0 % agreement), no torsional friction on the table and the stand 0.99× (99.0 %). MuJoCo's
other solver and cone (240 grasps): the CG solver is 0.83× at 96.3 %; pyramidal cones are 1.43×
but agree on only 86.3 % (44 successes against 59: the pyramid holds less than the Coulomb
cone it approximates, and the object's friction is the scene's randomised parameter, not ours
to raise). A faster lift of the same 1 m (482 grasps; the paper gives no lift speed): in 1.0 s
1.06× at 99.8 % (107 successes against 108), in 0.8 s 1.15× at 98.8 % but one-sided (102
against 108: all 6 changed outcomes are successes lost, a harsher test rather than the same
one); neither is adopted, the first for a 6 % gain that would leave every shipped evaluation
(measured with the 1.2 s lift) no longer re-created case for case. The
object's support hull against a plane (``TrialConfig.support_hull``, adopted) is measured here as
its opposite, "parts on the table box": today's settings are 1.09× faster than it at 98.3 %
agreement (482 grasps; cause agreement 95.0 %, successes 108 against 110, the changed outcomes
going both ways: 5 successes lost, 3 gained).

Run: ``.venv/bin/python benchmarks/sim_settings.py [--limit N] [--only ccd]`` (about 3
CPU-minutes at 482).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import mujoco
import numpy as np
from gm1_reference import outcome_kind, reference_set

from ddg.scene import scene_from_id
from ddg.sim import TrialConfig, model_for_scene, simulate

GOAL_AGREEMENT = 0.98
CANDIDATES = {
    "tolerance 1e-6": ({"tolerance": 1e-6}, TrialConfig()),
    "20 iterations": ({"iterations": 20, "ls_iterations": 10}, TrialConfig()),
    "2.5 ms, rest exit 0.3 s": (
        {},
        TrialConfig(timestep=0.0025, control_every=4, hold_min_duration=0.3, rest_window=0.2),
    ),
    "3 ms": ({}, TrialConfig(timestep=0.003, control_every=3)),
    "ccd tolerance 1e-4": ({"ccd_tolerance": 1e-4}, TrialConfig()),
    "ccd 1e-4, 10 ccd iterations": ({"ccd_tolerance": 1e-4, "ccd_iterations": 10}, TrialConfig()),
    "tolerance 1e-6, ccd 1e-4": ({"tolerance": 1e-6, "ccd_tolerance": 1e-4}, TrialConfig()),
    "parts on the table box": ({}, TrialConfig(support_hull=False)),
    "finger-finger condim 1": ({"condim:hand": 1}, TrialConfig()),
    "table and stand condim 3": ({"condim:support": 3}, TrialConfig()),
    "solver CG": ({"solver": int(mujoco.mjtSolver.mjSOL_CG)}, TrialConfig()),
    "pyramidal cones": ({"cone": int(mujoco.mjtCone.mjCONE_PYRAMIDAL)}, TrialConfig()),
    "lift 1 m in 1.0 s": ({}, TrialConfig(lift_duration=1.0)),
    "lift 1 m in 0.8 s": ({}, TrialConfig(lift_duration=0.8)),
}
"""Name → (MuJoCo option overrides, trial settings). "parts on the table box" is the trial
before the support hull, kept to measure it. ``condim:hand`` sets the hand geoms'
contact dimensionality, which only hand–hand contacts use (the object's priority 1 and the
table's and stand's priority 2 give theirs to every contact with the hand): 1 makes
finger–finger contacts frictionless, 1 constraint row instead of 4. ``condim:support`` sets the
table's and the stand's (no torsional friction on the supports, 3 rows instead of 4)."""


def _condim_geoms(sm, which: str) -> np.ndarray:
    if which == "hand":
        return np.flatnonzero(sm.hand_geom_mask)
    stand = [b for b in range(sm.model.nbody) if sm.model.body(b).name == "fixture"]
    return np.flatnonzero(
        (np.arange(sm.model.ngeom) == sm.table_geom) | np.isin(sm.model.geom_bodyid, stand)
    )


def _apply(sm, opts: dict) -> dict:
    """Set ``opts`` on the (cached, shared) model; returns what restores it."""
    saved = {}
    for k, v in opts.items():
        if k.startswith("condim:"):
            g = _condim_geoms(sm, k.split(":")[1])
            saved[k] = (g, sm.model.geom_condim[g].copy())
            sm.model.geom_condim[g] = v
        else:
            saved[k] = getattr(sm.model.opt, k)
            setattr(sm.model.opt, k, v)
    return saved


def _restore(sm, saved: dict) -> None:
    for k, v in saved.items():
        if k.startswith("condim:"):
            sm.model.geom_condim[v[0]] = v[1]
        else:
            setattr(sm.model.opt, k, v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="every k-th grasp, about N of them")
    ap.add_argument("--only", default="", help="run only the candidates whose name has this")
    args = ap.parse_args()
    ref = reference_set()
    n_all = len(ref["scene"])
    stride = 1 if args.limit is None else max(1, n_all // args.limit)
    idx = list(range(0, n_all, stride))[: args.limit]
    scenes = {s: scene_from_id(s) for s in dict.fromkeys(ref["scene"][idx].tolist())}
    chosen = {k: v for k, v in CANDIDATES.items() if args.only in k}
    settings = {"today": ({}, TrialConfig()), **chosen}
    cpu, steps = Counter(), Counter()
    causes: dict[str, list[str]] = {k: [] for k in settings}
    for i in idx:
        scene = scenes[str(ref["scene"][i])]
        for name, (opts, cfg) in settings.items():
            sm = model_for_scene(scene, config=cfg)
            saved = _apply(sm, opts)
            try:
                t = time.process_time()
                r = simulate(sm, ref["waypoints"][i], cfg)
                cpu[name] += time.process_time() - t
            finally:
                _restore(sm, saved)
            steps[name] += r.n_steps
            causes[name].append(r.cause or r.outcome)
    n = len(idx)
    base = n / cpu["today"]
    print(f"GM1 reference set: {n} grasps of {len(scenes)} test scenes")
    for name in settings:
        rate = n / cpu[name]
        pairs = zip(causes[name], causes["today"], strict=True)
        agree = np.mean([outcome_kind(a) == outcome_kind(b) for a, b in pairs])
        ok = "" if name == "today" else ("  ok" if agree >= GOAL_AGREEMENT else "  below goal")
        print(
            f"  {name:24s} {rate:5.2f} trials/core-s ({rate / base:4.2f}x), "
            f"{steps[name] / n:4.0f} steps/trial, {cpu[name] / steps[name] * 1e6:5.1f} us/step, "
            f"agreement {agree:.3f}{ok}, successes {causes[name].count('success')}"
        )


if __name__ == "__main__":
    main()
