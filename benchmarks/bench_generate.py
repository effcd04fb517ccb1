"""End-to-end data generation: grasps per core-second, and the speed-up of 2 workers over 1.

Generates the same planned scenes twice into fresh stores, once with one worker (in this
process) and once with two worker processes, at the paper's GM1 settings (10 grasps per type,
20 views, recordings on). Each scene runs every data-collection step: 20 rendered views, the GM1
proposal from I0, every grasp's trial, the pairing and the store's write. Printed per run:
grasps per core-second (CPU time of this process and its workers together, goal >= 8) and per
wall-second, and the ratio of the two runs' wall times (goal >= 1.8x). The GM is learned and each
object's convex parts computed before the timings (both are cached on disk in normal use).

Usage: ``python benchmarks/bench_generate.py [--scenes N] [--per-type K] [--split S]``
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from ddg.data._generate import GenerateConfig, generate, plan_scenes
from ddg.gm._pretrained import default_gm1

GOAL_GRASPS_PER_CORE_S = 8.0
GOAL_SPEED_UP = 1.8


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run(root: Path, config: GenerateConfig, workers: int) -> tuple[float, float, dict]:
    c0, t0 = _cpu(), time.perf_counter()
    summary = generate(root, config, workers=workers, progress=False)
    return time.perf_counter() - t0, _cpu() - c0, summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--per-type", type=int, default=10)
    ap.add_argument("--split", default="train")
    args = ap.parse_args()
    default_gm1()  # learn and cache the GM once, outside the timings
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id

    for sid in plan_scenes(args.split, args.scenes):  # convex parts: cached on disk
        make_object(parse_scene_id(sid)[0]).convex_parts()
    config = GenerateConfig(split=args.split, scenes=args.scenes, per_type=args.per_type)
    tmp = Path(tempfile.mkdtemp())
    t1, c1, s1 = run(tmp / "one", config, 1)
    t2, c2, s2 = run(tmp / "two", config, 2)
    assert s1["grasps"] == s2["grasps"], "both runs must do the same work"
    for name, t, c, s in (("1 worker ", t1, c1, s1), ("2 workers", t2, c2, s2)):
        rate = s["grasps"] / c
        print(
            f"{name}: {args.scenes} scenes, {s['grasps']} grasps in {t:.1f} s wall, {c:.1f} "
            f"core-s: {rate:.2f} grasps per core-second (goal >= {GOAL_GRASPS_PER_CORE_S:g}), "
            f"{s['grasps'] / t:.2f} per wall-second"
        )
    print(f"speed-up 2 workers / 1 worker = {t1 / t2:.2f}x  (goal >= {GOAL_SPEED_UP:g}x)")


if __name__ == "__main__":
    main()
