"""Benchmark of the native store on a store written the way ``ddg generate`` writes it.

Runs on the real-layout store of ``benchmarks/store_builder.py`` (one ``write_scene`` per
scene: 20 depth images, clouds, 100 trajectories and recordings each) and times, each beside
a baseline measured in the same run:

* a 3-column filtered count and a 100-row page (goal ≤ 0.2 s) vs. a full pyarrow read of the
  index filtered in memory (no pushdown);
* one random grasp's arrays (goal ≤ 20 ms) and one scene's bundle — what the viewer draws
  when it opens a scene, ``ddg_viz``'s ``SceneBundle``: scene arrays, clouds, grasp rows —
  (goal ≤ 0.1 s), on the per-scene groups before compaction and on the merged groups after;
* the same grasp reads through zarr and DuckDB alone (the readers before the direct chunk
  reads and index point lookups of ``ddg.data._chunks`` / ``_locate``), on the same store;
* ``compact`` itself: its time, the files under ``arrays/`` before and after, and the peak
  extra disk it took (free disk sampled every 0.2 s). By default it runs bounded
  (``compact(bounded=True, prune_older_than=0)``: one batch of ``--array-scenes`` scenes merged,
  swapped in and its old groups pruned before the next), so a store as large as the free disk
  can be compacted; ``--no-prune`` merges everything first and keeps the retired groups (the
  extra disk is then a copy of the store).

    .venv/bin/python benchmarks/store_builder.py --root out/bench_store_real   # first
    .venv/bin/python benchmarks/bench_store.py [--root out/bench_store_real] [--no-prune]

A store that is already compacted is measured as is (the before figures are then skipped).

Measured on this project's 2-core machine, on a 20,000-scene store (2M grasps, 66.5 GB; built
to 18,496 scenes, when the disk was full, compacted, then extended to 20,000 and compacted
again, ``--array-scenes 1024``): count 34 ms, page 40 ms, one grasp's arrays 16 ms (28 ms from
the per-scene groups), one scene's bundle 58 ms (67 ms); compaction 1,070,980 → 6,199 files in
2,137 s with at most 3.45 GB of extra disk, then the 1,504 new scenes in 175 s.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import statistics
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
from store_builder import dir_bytes

from ddg.data import Dataset, compact
from ddg.data import _arrays as arrays_mod
from ddg.data import _locate as locate_mod

WHERE = "class = 'mug' AND outcome = 'failure' AND split = 'train'"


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
        f"{name:<34} {t * 1000:9.1f} ms  goal ≤ {goal * 1000:5.0f} ms  [{ok}]   "
        f"baseline ({base_name}) {base * 1000:9.1f} ms  → {base / t:6.1f}×",
        flush=True,
    )


def bundle(ds: Dataset, scene_id: str):
    """What the viewer loads to draw a scene (its SceneBundle when ddg_viz is importable)."""
    try:
        from ddg_viz._scene_data import SceneBundle
    except ImportError:
        a = ds.scene_arrays(scene_id)
        ds.grasps(f"scene_id = '{scene_id}'")
        return a
    return SceneBundle(ds, scene_id)


@contextlib.contextmanager
def disk_peak(path: Path, every_s: float = 0.2):
    """Yields a dict whose "peak" becomes the most disk taken under ``path``'s file system
    since entry (free disk at entry minus the lowest free disk seen), in bytes."""
    start = shutil.disk_usage(path).free
    out, stop = {"peak": 0}, threading.Event()

    def sample():
        while not stop.wait(every_s):
            out["peak"] = max(out["peak"], start - shutil.disk_usage(path).free)

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    try:
        yield out
    finally:
        stop.set()
        t.join()


def files_under(path: Path) -> int:
    return sum(len(f) for _, _, f in os.walk(path))


@contextlib.contextmanager
def zarr_and_duckdb_only():
    """Reads as before the point-read path: every slice through zarr, every lookup DuckDB."""

    class _NoDirect:
        @staticmethod
        def open(path):
            return None

    saved = arrays_mod.RowReader, locate_mod.MAX_FILES
    arrays_mod.RowReader, locate_mod.MAX_FILES = _NoDirect, -1
    try:
        yield
    finally:
        arrays_mod.RowReader, locate_mod.MAX_FILES = saved


def arrays_timings(ds: Dataset, seed: int) -> tuple[float, float]:
    """Median time of one random grasp's arrays and one random scene's bundle."""
    rng = np.random.default_rng(seed)
    n = ds.count()
    gids = ds.grasps(
        columns=["grasp_id"], limit=4000, offset=int(rng.integers(0, max(1, n - 4000)))
    )
    pick = iter(rng.choice(gids.column(0).to_numpy(), 64).tolist())
    t_grasp = timed(lambda: ds.grasp_arrays(next(pick)), repeat=15)
    sids = ds.scenes(columns=["scene_id"]).column(0).to_numpy(zero_copy_only=False)
    spick = iter(rng.choice(sids, 32).tolist())
    t_scene = timed(lambda: bundle(ds, next(spick)), repeat=9)
    return t_grasp, t_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("out/bench_store_real"))
    ap.add_argument(
        "--no-prune", action="store_true", help="merge all batches first, keep the retired groups"
    )
    ap.add_argument("--array-scenes", type=int, default=1024, help="scenes per merged group")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not (args.root / "meta" / "info.json").is_file():
        raise SystemExit(
            f"no store at {args.root}; build it first: .venv/bin/python "
            f"benchmarks/store_builder.py --root {args.root}"
        )
    ds = Dataset.open(args.root)
    n, n_scenes = ds.count(), ds.count_scenes()
    live = set(ds.scenes(columns=["array_shard"]).column(0).to_pylist())
    print(
        f"{args.root}: {n_scenes:,} scenes, {n:,} grasps, {len(live):,} array groups, "
        f"{files_under(args.root / 'arrays'):,} files under arrays/; filter: {WHERE}",
        flush=True,
    )
    before = None
    if any(not s.startswith("m-") for s in live):
        # the index first (``ddg generate`` writes one index file per scene too), so that the
        # baseline isolates what merging the arrays changes
        t0 = time.perf_counter()
        out = compact(args.root, arrays=False)
        print(
            f"index-only compact: {time.perf_counter() - t0:.1f} s, index files "
            f"{out['before']:,} → {out['after']}",
            flush=True,
        )
        before = arrays_timings(ds, args.seed)
        print(
            f"per-scene groups: one grasp's arrays {before[0] * 1000:.1f} ms, "
            f"one scene's bundle {before[1] * 1000:.1f} ms",
            flush=True,
        )
        size = dir_bytes(args.root)
        bounded = not args.no_prune
        t0 = time.perf_counter()
        with disk_peak(args.root) as disk:
            out = compact(
                args.root,
                array_scenes=args.array_scenes,
                bounded=bounded,
                prune_older_than=0 if bounded else None,
                progress=lambda s: (
                    print("  " + s, flush=True) if "batch" in s or "index" in s else None
                ),
            )
        t_compact = time.perf_counter() - t0
        print(
            f"compact ({'bounded, each batch pruned' if bounded else 'retired groups kept'}): "
            f"{t_compact:.1f} s ({n_scenes / t_compact:.0f} scenes/s); index files "
            f"{out['before']} → {out['after']}; array groups {out['arrays_before']:,} → "
            f"{out['arrays_after']}; files under arrays/ {out['files_before']:,} → "
            f"{out['files_after']:,}; peak extra disk {disk['peak'] / 1e9:.2f} GB for a "
            f"{size / 1e9:.2f} GB store ({disk['peak'] / size:.3f}×)",
            flush=True,
        )
        print(
            f"  {out['pruned']:,} retired groups pruned; files under arrays/ now "
            f"{files_under(args.root / 'arrays'):,}"
            + (" (--no-prune: the retired groups are kept)" if args.no_prune else ""),
            flush=True,
        )
    files = ds.query.files("grasps")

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
    report("page of 100 rows", timed(page), 0.2, base_scan, "full scan")
    with zarr_and_duckdb_only():
        old = arrays_timings(Dataset.open(args.root), args.seed + 1)
    t_grasp, t_scene = arrays_timings(ds, args.seed + 1)
    if before is None:
        print("(store was compacted before this run: no per-scene baseline)")
        before = (float("nan"), float("nan"))
    report("one random grasp's arrays", t_grasp, 0.02, before[0], "per-scene groups")
    report("one scene's bundle (viewer)", t_scene, 0.1, before[1], "per-scene groups")
    report("  the same grasps", t_grasp, 0.02, old[0], "zarr + DuckDB reads")
    report("  the same bundles", t_scene, 0.1, old[1], "zarr + DuckDB reads")


if __name__ == "__main__":
    main()
