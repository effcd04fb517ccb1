"""Benchmark of the grasp trial: trials per core-second at today's settings against the old ones.

(a) The GM1 reference set (``gm1_reference.py``: 500 GM1 grasps from 25 test scenes, evenly
    spaced GM ranks), models compiled once. Each grasp runs under the current ``TrialConfig`` and
    under the settings before issue #16 (``LEGACY``: MuJoCo's auto Jacobian, the full 2 s hold,
    every convex part against the table box instead of the object's support hull),
    alternately, so both see the same machine load. Printed: trials per CPU-second of this
    process (``time.process_time``) for each, their ratio, and the fidelity check: the share of
    grasps whose outcome (success / failure / collided) and whose failure cause agree. Goals:
    >= 10 trials per core-second, outcome agreement >= 98 %.
(b) One trial, then a replay of exactly its mocap/actuator sequence with bare ``mj_step`` calls on
    the same compiled model (checked to reach the same final state, bit for bit). The ratio of
    the trial's time (precheck, control, checks, recording and all) to the bare stepping.
    Goal: <= 1.2.

Run: ``.venv/bin/python benchmarks/bench_sim.py [--limit N] [--no-record] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import mujoco
import numpy as np
import trimesh
from gm1_reference import outcome_kind, reference_set

from ddg.hands import load_hand
from ddg.scene import scene_from_id
from ddg.sim import TrialConfig, build_model, model_for_scene, power_grasp_for_cylinder, simulate

GOAL_TRIALS_PER_CORE_S = 10.0
GOAL_AGREEMENT = 0.98
GOAL_RATIO = 1.2
LEGACY = TrialConfig(jacobian="auto", hold_rest_exit=False, support_hull=False)
"""The trial settings before issue #16 (the same protocol; no early hold exit, dense Jacobian,
every convex part against the table box)."""


def _cylinder(r: float, h: float, z0: float = 0.0) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=h, sections=24)
    m.apply_translation([0.0, 0.0, z0 + h / 2])
    return m


def bench_reference(limit: int | None, record: bool) -> None:
    ref = reference_set()
    n = len(ref["scene"]) if limit is None else min(limit, len(ref["scene"]))
    configs = {"now": TrialConfig(record=record), "before": LEGACY.replace(record=record)}
    t0 = time.process_time()
    scenes = {sid: scene_from_id(sid) for sid in dict.fromkeys(ref["scene"][:n].tolist())}
    for scene in scenes.values():
        for cfg in configs.values():
            model_for_scene(scene, config=cfg)
    t_build = time.process_time() - t0
    cpu = Counter()
    steps = Counter()
    causes: dict[str, list[str]] = {k: [] for k in configs}
    for i in range(n):
        scene = scenes[str(ref["scene"][i])]
        order = list(configs) if i % 2 == 0 else list(configs)[::-1]
        for name in order:
            t = time.process_time()
            r = simulate(scene, ref["waypoints"][i], configs[name])
            cpu[name] += time.process_time() - t
            steps[name] += r.n_steps
            causes[name].append(r.cause or r.outcome)
    rate = {k: n / cpu[k] for k in configs}
    now, before = causes["now"], causes["before"]
    agree = np.mean([outcome_kind(a) == outcome_kind(b) for a, b in zip(now, before, strict=True)])
    agree_cause = np.mean([a == b for a, b in zip(now, before, strict=True)])
    print(
        f"(a) GM1 reference set: {n} grasps of {len(scenes)} test scenes "
        f"(recording {'on' if record else 'off'}); models compiled in {t_build:.1f} CPU-s, once"
    )
    for name in configs:
        print(
            f"    {name:6s}: {rate[name]:5.2f} trials per core-second, "
            f"{steps[name] / n:6.0f} steps per trial, "
            f"{cpu[name] / max(steps[name], 1) * 1e6:5.1f} CPU-us per step"
        )
    print(f"    outcomes now   : {dict(Counter(now).most_common())}")
    print(f"    outcomes before: {dict(Counter(before).most_common())}")
    print(
        f"    ratio now / before = {rate['now'] / rate['before']:.2f}x; "
        f"{rate['now']:.2f} trials per core-second (goal >= {GOAL_TRIALS_PER_CORE_S:g})"
    )
    changed = Counter((b, a) for a, b in zip(now, before, strict=True) if a != b)
    print(
        f"    fidelity: outcome agreement {agree:.3f} (goal >= {GOAL_AGREEMENT:g}), "
        f"cause agreement {agree_cause:.3f}; changed (before -> now): "
        + (", ".join(f"{b} -> {a}: {c}" for (b, a), c in changed.most_common()) or "none")
    )


def bench_overhead(hand, repeat: int, record: bool) -> None:
    parts = [_cylinder(0.033, 0.12)]
    sm = build_model(hand, parts, np.zeros(3), np.array([1.0, 0, 0, 0]), 0.3, 0.9)
    w = power_grasp_for_cylinder(hand, np.zeros(3), 0.033, 0.12)
    cfg = TrialConfig(record=record)
    simulate(sm, w, cfg)  # warm caches
    # Capture the exact control sequence the trial gives mj_step, and its start state.
    calls: list[tuple[np.ndarray, np.ndarray, np.ndarray, int]] = []
    start: list[np.ndarray] = []
    real_step = mujoco.mj_step

    sig = mujoco.mjtState.mjSTATE_INTEGRATION

    def spy(m, d, nstep=1):
        if not calls:
            state = np.empty(mujoco.mj_stateSize(m, sig))
            mujoco.mj_getState(m, d, state, sig)
            start.append(state)
        calls.append((d.mocap_pos.copy(), d.mocap_quat.copy(), d.ctrl.copy(), nstep))
        real_step(m, d, nstep)

    mujoco.mj_step = spy
    try:
        result = simulate(sm, w, cfg)
    finally:
        mujoco.mj_step = real_step
    final = sm.data.qpos.copy()
    m, d = sm.model, sm.data
    trial_t, raw_t = [], []
    for _ in range(repeat):
        t0 = time.process_time()
        simulate(sm, w, cfg)
        trial_t.append(time.process_time() - t0)
        mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, start[0], sig)
        t0 = time.process_time()
        for pos, quat, ctrl, nstep in calls:
            d.mocap_pos[:] = pos
            d.mocap_quat[:] = quat
            d.ctrl[:] = ctrl
            real_step(m, d, nstep)
        raw_t.append(time.process_time() - t0)
    same = np.array_equal(final, d.qpos)
    steps = sum(c[3] for c in calls)
    t_trial, t_raw = min(trial_t), min(raw_t)
    print(
        f"(b) one can trial ({result.outcome}, recording {'on' if cfg.record else 'off'}), "
        f"{steps} steps in {len(calls)} mj_step calls"
    )
    print(f"    trial {t_trial * 1e3:.1f} CPU-ms; bare mj_step replay {t_raw * 1e3:.1f} CPU-ms")
    print(f"    replay reaches the trial's final state bit for bit: {same}")
    print(f"    ratio trial / mj_step = {t_trial / t_raw:.3f}  (goal <= {GOAL_RATIO:g})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="first N reference grasps")
    parser.add_argument("--no-record", action="store_true", help="trials without recordings")
    parser.add_argument("--repeat", type=int, default=3, help="repeats of the overhead trial")
    args = parser.parse_args()
    bench_reference(args.limit, record=not args.no_record)
    for record in (True, False):  # recordings on (as `ddg generate`), off (`--no-record`)
        bench_overhead(load_hand("dlr2"), max(3, args.repeat), record)


if __name__ == "__main__":
    main()
