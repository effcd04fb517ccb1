"""Speed-up of data generation with 2 worker processes over 1 (goal ≥ 1.8×).

Generates the same planned scenes twice into fresh stores, once with one worker and once with
two, and prints scenes/s, grasps/s and the ratio. Scenes are independent, so the ideal is 2×;
the gap is process start-up, the single writer and the uneven scene lengths.

Usage: ``python benchmarks/bench_generate.py [--scenes N] [--per-type K] [--split S]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ddg.data._generate import GenerateConfig, generate
from ddg.gm._pretrained import default_gm1


def run(root: Path, config: GenerateConfig, workers: int) -> tuple[float, dict]:
    t0 = time.perf_counter()
    summary = generate(root, config, workers=workers, progress=False)
    return time.perf_counter() - t0, summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--per-type", type=int, default=3)
    ap.add_argument("--split", default="train")
    args = ap.parse_args()
    default_gm1()  # learn and cache the GM once, outside the timings
    config = GenerateConfig(split=args.split, scenes=args.scenes, per_type=args.per_type)
    tmp = Path(tempfile.mkdtemp())
    t1, s1 = run(tmp / "one", config, 1)
    t2, s2 = run(tmp / "two", config, 2)
    for name, t, s in (("1 worker ", t1, s1), ("2 workers", t2, s2)):
        print(f"{name}: {args.scenes} scenes, {s['grasps']} grasps in {t:.1f} s "
              f"({args.scenes / t:.3f} scenes/s, {s['grasps'] / t:.2f} grasps/s)")  # fmt: skip
    assert s1["grasps"] == s2["grasps"], "both runs must do the same work"
    print(f"speed-up 2 workers / 1 worker = {t1 / t2:.2f}x  (goal >= 1.8x)")


if __name__ == "__main__":
    main()
