"""Benchmark of the grasp trial: trials per core-second, and trial wall time over raw mj_step.

(a) A fixed set of 5 scenes (can, box, bottle, ball, mug-like; own shapes, so the figure does not
    depend on the object library) × 4 scripted grasps, single process, models compiled once.
    Reported as trials per CPU-second of this process (``time.process_time``). Goal: >= 5.
(b) One trial, then a replay of exactly its mocap/actuator sequence with bare ``mj_step`` calls on
    the same compiled model (checked to reach the same final state, bit for bit). The ratio of
    the trial's time (precheck, control, checks, recording and all) to the bare stepping.
    Goal: <= 1.3.

Run: ``.venv/bin/python benchmarks/bench_sim.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import trimesh

from ddg.hands import load_hand
from ddg.sim import TrialConfig, build_model, power_grasp_for_cylinder, simulate

GOAL_TRIALS_PER_CORE_S = 5.0
GOAL_RATIO = 1.3


def _cylinder(r: float, h: float, z0: float = 0.0) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=h, sections=24)
    m.apply_translation([0.0, 0.0, z0 + h / 2])
    return m


def _scenes():
    """(name, parts, mass kg, friction, grasp radius m, grasp height m)."""
    box = trimesh.creation.box(extents=[0.06, 0.06, 0.11])
    box.apply_translation([0, 0, 0.055])
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.035)
    ball.apply_translation([0, 0, 0.035])
    handle = trimesh.creation.box(extents=[0.02, 0.012, 0.06])
    handle.apply_translation([0.045, 0, 0.05])
    return [
        ("can", [_cylinder(0.033, 0.12)], 0.3, 0.9, 0.033, 0.12),
        ("box", [box], 0.25, 0.8, 0.03, 0.11),
        ("bottle", [_cylinder(0.03, 0.14), _cylinder(0.012, 0.05, 0.14)], 0.06, 0.7, 0.03, 0.14),
        ("ball", [ball], 0.06, 0.9, 0.035, 0.07),
        ("mug", [_cylinder(0.035, 0.1), handle], 0.3, 0.6, 0.035, 0.1),
    ]


def _grasps(hand, radius: float, height: float) -> list[np.ndarray]:
    out = []
    for yaw, gap in ((0.0, 0.006), (np.pi / 2, 0.006), (np.pi, 0.01), (-np.pi / 3, 0.003)):
        out.append(
            power_grasp_for_cylinder(hand, np.zeros(3), radius, height, approach_yaw=yaw, gap=gap)
        )
    return out


def bench_throughput(hand, repeat: int) -> None:
    t0 = time.process_time()
    models = []
    for name, parts, mass, friction, r, h in _scenes():
        sm = build_model(hand, parts, np.zeros(3), np.array([1.0, 0, 0, 0]), mass, friction)
        models.append((name, sm, _grasps(hand, r, h)))
    t_build = time.process_time() - t0
    cfg = TrialConfig()
    counts: dict[str, int] = {}
    steps = 0
    n = 0
    t0 = time.process_time()
    w0 = time.perf_counter()
    for _ in range(repeat):
        for _name, sm, grasps in models:
            for w in grasps:
                r = simulate(sm, w, cfg)
                counts[r.cause or r.outcome] = counts.get(r.cause or r.outcome, 0) + 1
                steps += r.n_steps
                n += 1
    cpu = time.process_time() - t0
    wall = time.perf_counter() - w0
    rate = n / cpu
    print(f"(a) {len(models)} scenes x {len(models[0][2])} grasps x {repeat} repeats = {n} trials")
    print(f"    outcomes: {dict(sorted(counts.items()))}")
    print(f"    model build+compile: {t_build:.2f} CPU-s for {len(models)} scenes (once, cached)")
    print(
        f"    {rate:.2f} trials per core-second  (goal >= {GOAL_TRIALS_PER_CORE_S:g}); "
        f"{cpu / steps * 1e6:.1f} CPU-us per physics step; wall {n / wall:.2f} trials/s"
    )
    print(
        f"    including compile: {n / (cpu + t_build):.2f} trials per core-second "
        "(recording on, 33 Hz)"
    )


def bench_overhead(hand, repeat: int) -> None:
    parts = [_cylinder(0.033, 0.12)]
    sm = build_model(hand, parts, np.zeros(3), np.array([1.0, 0, 0, 0]), 0.3, 0.9)
    w = power_grasp_for_cylinder(hand, np.zeros(3), 0.033, 0.12)
    cfg = TrialConfig()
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
    print(f"(b) one can trial ({result.outcome}), {steps} steps in {len(calls)} mj_step calls")
    print(f"    trial {t_trial * 1e3:.1f} CPU-ms; bare mj_step replay {t_raw * 1e3:.1f} CPU-ms")
    print(f"    replay reaches the trial's final state bit for bit: {same}")
    print(f"    ratio trial / mj_step = {t_trial / t_raw:.3f}  (goal <= {GOAL_RATIO:g})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="repeats of the trial set")
    args = parser.parse_args()
    hand = load_hand("dlr2")
    bench_throughput(hand, args.repeat)
    bench_overhead(hand, max(3, args.repeat))


if __name__ == "__main__":
    main()
