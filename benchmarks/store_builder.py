"""Build a benchmark store the way ``ddg generate`` writes it: one ``write_scene`` per scene.

Real layout and real sizes per scene, synthetic contents: 20 kept views with (224, 224) uint16
DDG-encoded depth and a world point cloud each, ~100 grasps with trajectories, and a trial
recording for ~86 % of them (the bundled ``data/demo`` store's share), with its frame counts
(26–133 frames, median 37) and contacts (~7.5 per frame). Depth images and clouds are drawn
from the demo store's own views (clouds jittered by 0.1 mm), so they compress like real ones;
``--measure`` prints the demo's per-scene size beside a freshly built scene's.

Resumable and parallel: ``--workers`` processes each own a ``DatasetWriter`` over disjoint scene
indices (the store takes concurrent writers; a scene is one atomic shard) and skip committed
scenes, so a re-run continues where the last one stopped. It stops at ``--scenes``, after
``--minutes``, or when free disk would fall below ``--min-free-gb`` plus one compaction batch
of ``--batch-scenes`` scenes: ``bench_store.py`` compacts batch by batch, pruning each batch's
old groups before it writes the next (``compact(bounded=True)``), so that is all the extra
disk it needs. Before compaction a scene's ~58 small files take ~3.9 MB of disk for 3.35 MB of
data; compacted, ~3.35 MB. So when the disk fills first, compact the store
(``ddg compact ROOT --bounded --prune-after 0``) and run the builder again: it appends the
missing scenes as new per-scene groups.

    .venv/bin/python benchmarks/store_builder.py --root out/bench_store_real --scenes 20000 \
        --workers 2 --minutes 30
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import queue
import shutil
import time
from pathlib import Path

import numpy as np

from ddg.data import Dataset, DatasetWriter
from ddg.data._synthetic import synthetic_scene, synthetic_scene_id
from ddg.sim import TrialRecording

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
N_GRASPS, N_VIEWS, N_JOINTS = 100, 20, 20
P_RECORDED = 0.86
CONTACTS_PER_FRAME = 7.5


def templates(demo: Path = DEMO) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """The demo store's depth images (N, 224, 224) uint16, clouds and recorded frame counts."""
    ds = Dataset.open(demo)
    depth, clouds = [], []
    for sid in ds.scenes(columns=["scene_id"]).column(0).to_pylist():
        a = ds.scene_arrays(sid)
        depth.append(a["depth"])
        clouds.extend(a["clouds"] or [])
    frames = ds.grasps(columns=["rec_frames"]).column(0).to_numpy()
    ds.close()
    return np.concatenate(depth), clouds, frames[frames > 0]


def _recording(rng: np.random.Generator, n_frames: int) -> TrialRecording:
    """A trial of ``n_frames`` frames at 33 Hz: smooth wrist, joint and object paths plus a few
    mm of noise (sensor-like entropy), 0–15 contacts per frame."""
    t = np.arange(n_frames, dtype=np.float32) / 33.0
    s = np.linspace(0, 1, n_frames)[:, None]
    p0, p1 = rng.normal(0, 0.15, 3), rng.normal(0, 0.03, 3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    wrist = np.concatenate([p0 + s * (p1 - p0), np.broadcast_to(q, (n_frames, 4))], axis=1)
    wrist = wrist + rng.normal(0, 1e-3, wrist.shape)
    j0, j1 = rng.uniform(0.1, 0.3, N_JOINTS), rng.uniform(0.3, 1.4, N_JOINTS)
    joints = j0 + s * (j1 - j0) + rng.normal(0, 1e-3, (n_frames, N_JOINTS))
    obj = np.concatenate([np.zeros((n_frames, 3)), np.tile([1.0, 0, 0, 0], (n_frames, 1))], 1)
    obj = obj + rng.normal(0, 1e-4, obj.shape)
    per = rng.integers(0, int(2 * CONTACTS_PER_FRAME) + 1, n_frames)
    c = int(per.sum())
    normal = rng.normal(size=(c, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return TrialRecording(
        time=t,
        phase=np.minimum(np.arange(n_frames) * 4 // n_frames, 3).astype(np.int8),
        wrist=wrist.astype(np.float32),
        joints=joints.astype(np.float32),
        object_pose=obj.astype(np.float32),
        contact_offsets=np.concatenate([[0], np.cumsum(per)]).astype(np.int32),
        contact_pos=rng.normal(0, 0.05, (c, 3)).astype(np.float32),
        contact_normal=normal.astype(np.float32),
        contact_force=rng.uniform(0, 5, c).astype(np.float32),
        contact_link=rng.integers(0, 21, c).astype(np.int16),
    )


def scene_inputs(index: int, tpl, seed: int = 0) -> dict:
    """``write_scene`` keyword arguments of benchmark scene ``index`` (deterministic)."""
    depth_t, clouds_t, frames_t = tpl
    kw = synthetic_scene(index, N_GRASPS, N_VIEWS, seed=seed, recordings=False)
    rng = np.random.default_rng([seed, index, 1])
    pick = rng.integers(0, len(depth_t), N_VIEWS)
    kw["depth"] = [depth_t[k] for k in pick]
    kw["clouds"] = [
        clouds_t[k % len(clouds_t)] + rng.normal(0, 1e-4, clouds_t[k % len(clouds_t)].shape)
        for k in pick
    ]
    kw["recordings"] = [
        _recording(rng, int(rng.choice(frames_t)))
        if g.outcome != "collided" and rng.uniform() < P_RECORDED / 0.96
        else None
        for g in kw["grasps"]
    ]
    return kw


def dir_bytes(path: Path, on_disk: bool = False) -> int:
    """Bytes of the files under ``path``: their sizes, or (``on_disk``) the blocks they and
    their folders take, which for a scene's ~58 small files in ~85 folders is ~15 % more."""
    total = 0
    for dirpath, _, names in os.walk(path):
        if on_disk:
            total += os.stat(dirpath).st_blocks * 512
        for n in names:
            try:
                st = os.stat(os.path.join(dirpath, n))
            except FileNotFoundError:
                continue
            total += st.st_blocks * 512 if on_disk else st.st_size
    return total


def _worker(root: str, worker: int, workers: int, n: int, deadline: float, budget: int, q, parent):
    tpl = templates()
    w = DatasetWriter(root, orphan_age_s=3600.0, generation={"benchmark": "store_builder"})
    for i in range(worker, n, workers):
        if time.time() > deadline or shutil.disk_usage(root).free < budget:
            break
        if os.getppid() != parent:  # the builder was killed: stop between scenes, not after
            break
        if w.has_scene(synthetic_scene_id(i)):  # before building it: a resume skips fast
            continue
        w.write_scene(**scene_inputs(i, tpl))
        q.put(1)
    w.close()
    q.put(None)


def build(
    root: Path, n: int, workers: int, minutes: float, min_free_gb: float, batch_scenes: int
) -> None:
    root.mkdir(parents=True, exist_ok=True)
    DatasetWriter(root, orphan_age_s=3600.0, generation={"benchmark": "store_builder"}).close()
    have = Dataset.open(root).count_scenes()
    size = dir_bytes(root, on_disk=True)
    free = shutil.disk_usage(root).free
    per_scene = size / have if have else 3.9e6  # on disk, before compaction
    # stop when what is left would not hold one merged compaction batch plus the reserve
    stop_free = int(min_free_gb * 1e9 + batch_scenes * per_scene)
    room = free - stop_free
    print(
        f"{root}: {have:,} scenes committed ({size / 1e9:.2f} GB on disk); free "
        f"{free / 1e9:.1f} GB; "
        f"room for ~{max(0, int(room / per_scene)):,} more scenes; target {n:,}",
        flush=True,
    )
    deadline = time.time() + minutes * 60
    q: mp.Queue = mp.get_context("spawn").Queue()
    ctx = mp.get_context("spawn")
    procs = [
        ctx.Process(
            target=_worker,
            args=(str(root), k, workers, n, deadline, stop_free, q, os.getpid()),
        )
        for k in range(workers)
    ]
    for p in procs:
        p.start()
    t0, done, alive = time.time(), 0, workers
    while alive:
        try:
            item = q.get(timeout=10)
        except queue.Empty:
            dead = [p for p in procs if p.exitcode]
            if dead:
                for p in procs:
                    p.terminate()
                raise SystemExit(
                    f"a builder worker failed (exit code {dead[0].exitcode})"
                ) from None
            continue
        if item is None:
            alive -= 1
            continue
        done += 1
        if done % 100 == 0:
            rate = done / (time.time() - t0)
            left = n - have - done
            print(
                f"  +{done:,} scenes ({have + done:,}/{n:,}), {rate:.2f} scenes/s, "
                f"ETA {left / rate / 60:.0f} min, free {shutil.disk_usage(root).free / 1e9:.1f} GB",
                flush=True,
            )
    for p in procs:
        p.join()
        if p.exitcode:
            raise SystemExit(f"a builder worker failed (exit code {p.exitcode})")
    counts = DatasetWriter(root, orphan_age_s=3600.0).close()
    size, disk = dir_bytes(root), dir_bytes(root, on_disk=True)
    print(
        f"done: {counts['scenes']:,} scenes, {counts['grasps']:,} grasps, {size / 1e9:.2f} GB "
        f"({size / max(1, counts['scenes']) / 1e6:.2f} MB/scene; {disk / 1e9:.2f} GB on disk) "
        f"in {time.time() - t0:.0f} s",
        flush=True,
    )


def measure(root: Path) -> None:
    """Per-scene bytes and files of the demo store beside this builder's scenes."""
    for name, path in (("demo", DEMO), ("built", root)):
        if not (path / "arrays").is_dir():
            continue
        n = Dataset.open(path).count_scenes()
        files = sum(len(f) for _, _, f in os.walk(path / "arrays"))
        b = dir_bytes(path / "arrays")
        print(f"{name:>6}: {n:,} scenes, {b / n / 1e6:.2f} MB and {files / n:.0f} files per scene")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path("out/bench_store_real"))
    ap.add_argument("--scenes", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--min-free-gb", type=float, default=3.0)
    ap.add_argument(
        "--batch-scenes", type=int, default=1024, help="bench_store.py's compaction batch"
    )
    ap.add_argument("--measure", action="store_true", help="only compare per-scene sizes")
    args = ap.parse_args()
    if not args.measure:
        build(
            args.root, args.scenes, args.workers, args.minutes, args.min_free_gb, args.batch_scenes
        )
    measure(args.root)


if __name__ == "__main__":
    main()
