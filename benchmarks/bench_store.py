"""Benchmark of the native store at the paper's scale: 2.4 M grasp rows with trajectories.

Writes (or reuses, at ``--root``) a synthetic store — ~20k scenes × ~120 grasps, 20 classes,
3 splits, paper-like outcomes — through ``DatasetWriter.write_batch`` and ``compact``, then
times the viewer's and the CLI's hot paths against a baseline measured in the same run:

* filtered count and a 100-row page for a 3-column filter (goal ≤ 0.2 s each) vs. a full
  read of the index with pyarrow and an in-memory filter (no pushdown);
* one random grasp's arrays (goal ≤ 0.05 s) vs. reading the whole trajectory array of its
  shard.

    .venv/bin/python benchmarks/bench_store.py [--rows 2400000] [--root out/bench_store]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ddg.data import Dataset, DatasetWriter, compact
from ddg.data._arrays import ShardArrays
from ddg.data._synthetic import synthetic_batch

WHERE = "class = 'mug' AND outcome = 'failure' AND split = 'train'"


def build(root: Path, rows: int, per_shard: int, seed: int) -> None:
    n_scenes = max(1, rows // 120)
    t0 = time.perf_counter()
    w = DatasetWriter(root, generation={"synthetic": True, "rows": rows}, orphan_age_s=0)
    for first in range(0, n_scenes, per_shard):
        w.write_batch(*synthetic_batch(first, min(per_shard, n_scenes - first), seed=seed))
        print(f"  wrote scenes {first}..{min(first + per_shard, n_scenes) - 1}", flush=True)
    counts = w.close()
    t1 = time.perf_counter()
    merged = compact(root, target_rows=1_000_000)
    print(
        f"built {counts['grasps']:,} grasps in {counts['scenes']:,} scenes: write "
        f"{t1 - t0:.1f} s, compact {time.perf_counter() - t1:.1f} s "
        f"({merged['before']} → {merged['after']} index files)"
    )


def timed(fn, repeat: int = 5) -> float:
    fn()  # warm caches (file footers, DuckDB connection)
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def report(name: str, t: float, goal: float, base: float, base_name: str) -> None:
    ok = "ok" if t <= goal else "OVER"
    print(
        f"{name:<32} {t * 1000:9.1f} ms  goal ≤ {goal * 1000:5.0f} ms  [{ok}]   "
        f"baseline ({base_name}) {base * 1000:9.1f} ms  → {base / t:8.1f}× faster"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=2_400_000)
    ap.add_argument("--root", type=Path, default=Path("out/bench_store"))
    ap.add_argument("--scenes-per-shard", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if (args.root / "meta" / "info.json").is_file():
        print(f"reusing the store at {args.root}")
    else:
        build(args.root, args.rows, args.scenes_per_shard, args.seed)
    ds = Dataset.open(args.root)
    n = ds.count()
    files = ds.query.files("grasps")
    print(f"{n:,} grasp rows in {len(files)} index files; filter: {WHERE}")

    def scan():
        t = pq.read_table(files)
        m = pc.and_(
            pc.and_(pc.equal(t["class"], "mug"), pc.equal(t["outcome"], "failure")),
            pc.equal(t["split"], "train"),
        )
        return t.filter(m)

    base_scan = timed(scan, repeat=2)
    hits = ds.count(WHERE)
    assert hits == scan().num_rows
    report(f"count ({hits:,} hits)", timed(lambda: ds.count(WHERE)), 0.2, base_scan, "full scan")
    page = lambda: ds.grasps(WHERE, limit=100, offset=500, order_by="grasp_id")  # noqa: E731
    assert page().num_rows == min(100, max(0, hits - 500))
    report("page of 100 rows", timed(page), 0.2, base_scan, "full scan")

    rng = np.random.default_rng(1)
    ids = (
        ds.grasps(columns=["grasp_id"], limit=2000, offset=int(rng.integers(0, max(1, n - 2000))))
        .column(0)
        .to_numpy()
    )
    pick = iter(rng.choice(ids, 64).tolist())
    t_one = timed(lambda: ds.grasp_arrays(next(pick)), repeat=9)
    row = ds.grasp_arrays(int(ids[0]))["row"]
    shard = ShardArrays(ds.layout.array_group(row["array_shard"]))
    whole = lambda: shard.rows("traj_world", 0, 10**9)  # noqa: E731
    report(
        "one random grasp's arrays",
        t_one,
        0.05,
        timed(whole, repeat=2),
        f"whole traj array of its shard, {whole().shape[0]:,} rows",
    )


if __name__ == "__main__":
    main()
