"""Cached EM ranking vs one full forward per (image, grasp) pair, on one view.

Baseline: full forwards (image branch + head) batched ``--batch`` pairs at a time (the image
repeated), timed on ``--full-sample`` pairs and extrapolated to ``--candidates``. Cached:
``EMRanker`` (image features once, then the head over all candidates); for the paper EM2,
whose cached part is still a 9-conv stage per candidate, timed on ``--em2-paper-sample`` and
extrapolated. Random weights (timing only); best of ``--repeat`` runs except the paper full
forwards (run once). EM-G (``--emg``, on by default): the per-view part is the distance field
and z-buffer of a real view of the bundled store (``emg_view``); the baseline rebuilds it for
every pair, the cached ranker builds it once and scores all candidates in batches.
Run: ``.venv/bin/python benchmarks/bench_em.py``.

Training throughput (``--train``): samples per second and peak memory of training from a
:class:`ddg.em.StoreStream` on synthetic stores of ``--train-sizes`` grasps (default 20k and
200k; 20 views of DDG depth PNGs and clouds per scene, ~100 grasps a scene, one array group
per scene as ``ddg generate`` writes them, then ``compact``-ed as a finished store is: index
and array groups merged). The stores are built once under ``--train-root``, extended when
short and reused. Each (arch, size) runs in a child process, whose RSS high-water
(``os.wait4``) is its peak memory: index read, norm fit and ``--train-steps`` batches of the
training loop (EM1 lite on the stored pairing, SGD, batch 64; EM-G on up to 6 views a grasp,
Adam, batch 256). Throughput counts the (grasp, view) pairs of the timed batches over their
wall time, block reads and per-view encoding included (EM1's stored pairing: one pair a
grasp, so pairs/s = grasps/s). ``--train-baseline`` adds the in-memory ``store_source`` path
on the smallest store for comparison (it holds every view's image).
Run: ``.venv/bin/python benchmarks/bench_em.py --train``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from ddg.em import ARCHS, PRESETS, EMConfig, EMRanker, build_model


def _time(fn, repeat: int = 1) -> float:
    """Best of ``repeat`` wall-clock runs (on a shared machine the minimum is least noisy)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


@torch.no_grad()
def bench(arch: str, preset: str, args) -> dict:
    model = build_model(EMConfig(arch=arch, preset=preset), seed=0).eval()
    rng = np.random.default_rng(0)
    image = rng.random((224, 224, 3), dtype=np.float32)
    grasps = rng.normal(size=(args.candidates, 280)).astype(np.float32)
    x = torch.from_numpy(image).permute(2, 0, 1)[None]
    full_n = min(args.candidates, args.full_sample if preset == "paper" else args.candidates)
    g = torch.from_numpy(grasps)
    model(x, g[:1])  # warm-up

    def full():
        for s in range(0, full_n, args.batch):
            b = g[s : min(s + args.batch, full_n)]
            model(x.expand(len(b), -1, -1, -1), b)

    t_full = _time(full, args.repeat if preset == "lite" else 1) * args.candidates / full_n
    ranker = EMRanker(model, batch_size=args.ranker_batch)
    cached_n = args.candidates
    if arch == "em2" and preset == "paper":
        cached_n = min(args.candidates, args.em2_paper_sample)
    feats = ranker.image_features(image)

    def image_pass():
        ranker.clear_cache()
        ranker.image_features(image)

    t_img = _time(image_pass, args.repeat)
    t_head = _time(lambda: ranker.score(feats, grasps[:cached_n]), args.repeat)
    t_cached = t_img + t_head * args.candidates / cached_n
    return {
        "arch": arch,
        "preset": preset,
        "candidates": args.candidates,
        "full_s": round(t_full, 3),
        "full_timed_pairs": full_n,
        "cached_s": round(t_cached, 4),
        "cached_timed_pairs": cached_n,
        "image_features_s": round(t_img, 4),
        "speedup": round(t_full / t_cached, 1),
    }


@torch.no_grad()
def bench_emg(args) -> dict:
    from pathlib import Path

    from ddg.data import Dataset
    from ddg.em import EMG, EMGConfig, EMGInput, EMGRanker, emg_view
    from ddg.hands import load_hand

    demo = Path(__file__).resolve().parents[1] / "data" / "demo"
    with Dataset.open(demo) as ds:
        a = ds.scene_arrays("can_017-0")
    v = a["views"][0]
    view = EMGInput(a["clouds"][0], v.T_world_cam, v.intrinsics)
    torch.manual_seed(0)
    model = EMG(EMGConfig.for_hand(load_hand("dlr2"))).eval()
    # real camera-frame grasps of that view, repeated up to --candidates
    from ddg.data._frames import to_frame
    from ddg.em import grasp_vector
    from ddg.geometry import invert

    w = a["traj_world"]
    cam = to_frame(w, np.broadcast_to(invert(v.T_world_cam), (len(w), 4, 4)))
    g = np.resize(grasp_vector(cam, np.zeros(len(w), int)), (args.candidates, 280))
    gt = torch.from_numpy(np.ascontiguousarray(g, np.float32))
    full_n = min(args.candidates, args.full_sample)

    def full():
        for i in range(full_n):
            model(emg_view(view, model.config), gt[i : i + 1])

    t_full = _time(full, args.repeat) * args.candidates / full_n
    ranker = EMGRanker(model, batch_size=args.ranker_batch * 2)

    def cached():
        ranker.clear_cache()
        ranker.score(view, g)

    t_cached = _time(cached, args.repeat)
    t_view = _time(lambda: emg_view(view, model.config), args.repeat)
    return {"arch": "emg", "preset": "lite", "candidates": args.candidates,
            "full_s": round(t_full, 3), "full_timed_pairs": full_n,
            "cached_s": round(t_cached, 4), "cached_timed_pairs": args.candidates,
            "image_features_s": round(t_view, 4),
            "speedup": round(t_full / t_cached, 1)}  # fmt: skip


# -- training throughput and peak memory (--train) ------------------------------------------

_VIEWS = 20
_CLOUD_POINTS = 1024


def _views_of_scenes(rng: np.random.Generator, n_scenes: int) -> list[list]:
    from ddg.sensing import CARMINE_1_09, View, look_at

    out = []
    for _ in range(n_scenes):
        az = rng.uniform(0, 2 * np.pi, _VIEWS)
        el = np.radians(rng.uniform(30, 57, _VIEWS))
        eye = 0.8 * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
        out.append([View(look_at(e, (0.0, 0.0, 0.05)), CARMINE_1_09, v) for v, e in enumerate(eye)])
    return out


def _depth_pngs(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 224, 224) uint16 DDG PNGs of a tilted table with an object bump: smooth like real
    renders (so they compress like them), invalid (0) beyond a random far edge."""
    u = np.linspace(-1.0, 1.0, 224, dtype=np.float32)
    uu, vv = u[None, :, None], u[None, None, :]
    p = rng.uniform(size=(5, n, 1, 1)).astype(np.float32)
    d = 0.75 + 0.1 * (p[0] - 0.5) + 0.08 * (p[1] - 0.5) * uu + 0.12 * p[2] * vv
    d -= 0.08 * np.exp(-((uu - 0.4 * (p[3] - 0.5)) ** 2 + (vv - 0.4 * (p[4] - 0.5)) ** 2) / 0.05)
    png = np.round(np.clip(d, 0, 1.4) / 1.4 * 65535).astype(np.uint16)
    png[:, :, :6] = 0
    return png


def _clouds(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n * P, 3) float32 world points on the visible cap of a 4 cm sphere, 2 mm voxels."""
    d = rng.normal(size=(n, _CLOUD_POINTS, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d[..., 2] = np.abs(d[..., 2])
    pts = 0.04 * d + [0.0, 0.0, 0.05]
    return (np.round(pts / 0.002) * 0.002).astype(np.float32).reshape(-1, 3)


def build_train_store(root: Path, n_grasps: int, scenes_per_shard: int, seed: int = 0) -> None:
    """A synthetic store of at least ``n_grasps`` grasps with the arrays training reads; an
    existing (or interrupted) one is extended to that many, a complete one left as it is."""
    from ddg.data import Dataset, DatasetWriter, compact
    from ddg.data._frames import to_frame
    from ddg.data._records import view_columns
    from ddg.data._synthetic import synthetic_batch
    from ddg.geometry import invert

    t0 = time.perf_counter()
    gen = {"synthetic": True, "grasps": n_grasps, "views": _VIEWS}
    w = DatasetWriter(root, generation=gen, orphan_age_s=0)
    with Dataset.open(root) as ds:  # scenes are written in index order, each shard atomic
        first, have = ds.count_scenes(), ds.count()
    if have >= n_grasps:
        print(f"reusing {root} ({have:,} grasps)")
    while have < n_grasps:
        k = scenes_per_shard
        scenes, grasps, arrays = synthetic_batch(first, k, mean_grasps=100, seed=seed)
        rng = np.random.default_rng([seed, first, 1])
        views = _views_of_scenes(rng, k)
        cols = [view_columns(v) for v in views]
        for name in ("view_ids", "view_T_world_cam", "view_intrinsics"):
            scenes[name] = [c[name] for c in cols]
        scenes["n_views"] = np.full(k, _VIEWS, np.int32)
        scenes["view_row"] = np.arange(k, dtype=np.int32) * _VIEWS
        scenes["has_cloud"] = [True] * k
        grasps["view_id"] = grasps["view_id"] % _VIEWS
        scene_of = np.repeat(np.arange(k), scenes["n_grasps"])
        pairs = zip(scene_of.tolist(), grasps["view_id"].tolist(), strict=True)
        T_world_cam = np.stack([views[s][v].T_world_cam for s, v in pairs])
        arrays["traj_cam"] = to_frame(arrays["traj_world"], invert(T_world_cam)).astype(np.float32)
        arrays["depth"] = _depth_pngs(rng, k * _VIEWS)
        arrays["cloud_points"] = _clouds(rng, k * _VIEWS)
        arrays["cloud_offsets"] = np.arange(k * _VIEWS + 1, dtype=np.int64) * _CLOUD_POINTS
        w.write_batch(scenes, grasps, arrays)
        first, have = first + k, have + int(np.sum(scenes["n_grasps"]))
        if first % (100 * k) < k:
            print(f"  {root.name}: {first:,} scenes, {have:,} grasps", flush=True)
    counts = w.close()
    t1 = time.perf_counter()
    # as a finished store is: index files and array groups merged (a no-op when they are)
    m = compact(root, prune_older_than=0)
    if (m["before"], m["arrays_before"]) != (m["after"], m["arrays_after"]) or t1 - t0 > 1:
        print(f"built {root}: {counts['grasps']:,} grasps in {counts['scenes']:,} scenes, "
              f"{t1 - t0:.0f} s write, {time.perf_counter() - t1:.0f} s compaction ("
              f"{m['before']} -> {m['after']} index files, {m['arrays_before']} -> "
              f"{m['arrays_after']} array groups)", flush=True)  # fmt: skip


def train_child(job: dict) -> dict:
    """One timed training run (in its own process, so its RSS high-water is its own)."""
    from itertools import islice

    import ddg.data  # noqa: F401 - imported before the clock starts, as torch is
    from ddg.em import SamplingPolicy

    torch.manual_seed(0)
    root, steps, arch = Path(job["root"]), job["steps"], job["arch"]
    policy = SamplingPolicy()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    if arch == "emg":
        from ddg.em import EMG, EMGConfig, emg_stream
        from ddg.em._emg_train import _fit_batches, _train_batches
        from ddg.hands import load_hand

        model = EMG(EMGConfig.for_hand(load_hand("dlr2")))
        source = emg_stream(model, root, None, "all", max_views=6)
        t_index, t_norm = time.perf_counter() - t0, 0.0
        opt = torch.optim.Adam(model.mlp.parameters(), lr=1e-3, weight_decay=1e-4)
        batches = islice(_train_batches(source, policy, rng, job["batch"], 0, 1), steps)
        t1 = time.perf_counter()
        _, n = _fit_batches(model, opt, batches)
    else:
        from ddg.em import EMConfig, StoreStream, build_model, fit_input_norm
        from ddg.em._store_source import store_source
        from ddg.em._train import _collate, _run, _StreamLoader
        from ddg.hands import load_hand

        if job["baseline"]:
            source = store_source(root)
        else:
            source = StoreStream(root, views="paired")
        t_index = time.perf_counter() - t0
        config = EMConfig.for_hand(load_hand("dlr2"), arch=arch, preset="lite")
        rows = policy.train_indices(source.tags, rng) if job["baseline"] else None
        config = config.with_norm(fit_input_norm(source, rows, policy=policy))
        t_norm = time.perf_counter() - t0 - t_index
        import dataclasses

        model = build_model(dataclasses.replace(config, frozen_image_layers=0), seed=0).train()
        opt = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.01,
                              momentum=0.9)  # fmt: skip
        if job["baseline"]:
            from torch.utils.data import DataLoader, Subset

            rows = policy.train_indices(source.tags, rng)
            loader = DataLoader(Subset(source, rows.tolist()), job["batch"], collate_fn=_collate)
        else:
            plan = source.plan(policy, rng)
            loader = _StreamLoader(source, plan, job["batch"], np.random.default_rng(1), 0, 1)
        t1 = time.perf_counter()
        loss, _, conf, _ = _run(model, islice(loader, steps), opt, "cpu", None)
        n = int(conf.sum())
    dt = time.perf_counter() - t1
    index_mb = source.index.nbytes / 2**20 if hasattr(source, "index") else float("nan")
    return {"pairs": len(source), "grasps": int(len(source.tags)), "index_s": round(t_index, 1),
            "index_mb": round(index_mb, 1),
            "norm_s": round(t_norm, 1), "steps": steps, "samples": n, "train_s": round(dt, 1),
            "pairs_per_s": round(n / dt, 1)}  # fmt: skip


def _run_child(job: dict) -> dict:
    """``job`` in a fresh interpreter; adds its peak RSS (MB) from the kernel's accounting."""
    cmd = [sys.executable, __file__, "--train-child", json.dumps(job)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    out = p.stdout.read()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode:
        raise SystemExit(f"training child failed ({p.returncode}): {job}")
    return {**json.loads(out.strip().splitlines()[-1]), "peak_rss_mb": usage.ru_maxrss / 1024}


def bench_train(args) -> None:
    sizes = sorted(args.train_sizes)
    for n in sizes:
        build_train_store(args.train_root / f"store_{n}", n, args.train_scenes_per_shard)
    jobs = [(arch, n, False) for arch in args.train_arch for n in sizes]
    if args.train_baseline:
        jobs.append(("em1", sizes[0], True))
    peaks: dict[tuple[str, bool], dict[int, float]] = {}
    for arch, n, baseline in jobs:
        batch = args.emg_batch if arch == "emg" else args.train_batch
        job = {"root": str(args.train_root / f"store_{n}"), "arch": arch, "steps": args.train_steps,
               "batch": batch, "baseline": baseline}  # fmt: skip
        r = _run_child(job)
        peaks.setdefault((arch, baseline), {})[n] = r["peak_rss_mb"]
        how = "in memory (store_source)" if baseline else "streamed"
        print(f"{arch} {how:>24}: {r['grasps']:>8,} grasps ({r['pairs']:,} pairs) | index "
              f"{r['index_s']:5.1f} s ({r['index_mb']:.1f} MB), norm {r['norm_s']:5.1f} s | "
              f"{r['samples']} pairs in "
              f"{r['train_s']:6.1f} s = {r['pairs_per_s']:7.1f} pairs/s | peak RSS "
              f"{r['peak_rss_mb']:7.0f} MB", flush=True)  # fmt: skip
    for (arch, baseline), by_n in peaks.items():
        if baseline or len(by_n) < 2:
            continue
        lo, hi = by_n[sizes[0]], by_n[sizes[-1]]
        ok = "ok" if abs(hi / lo - 1) < 0.2 else "OVER"
        print(
            f"{arch}: peak memory {sizes[-1]:,} / {sizes[0]:,} grasps = {hi / lo:.3f} "
            f"(goal: differ by < 20 %) [{ok}]"
        )


def _print(r: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(r))
        return
    print(
        f"{r['arch']} {r['preset']:5s}: full {r['full_s']:8.3f} s "
        f"({r['full_timed_pairs']} timed) | "
        f"cached {r['cached_s']:8.4f} s ({r['cached_timed_pairs']} timed, view "
        f"{r['image_features_s']:.4f} s) | speed-up {r['speedup']:7.1f}×"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--candidates", type=int, default=1000)
    p.add_argument("--batch", type=int, default=50, help="pairs per full forward (baseline)")
    p.add_argument("--ranker-batch", type=int, default=500, help="grasps per cached head pass")
    p.add_argument("--full-sample", type=int, default=20, help="paper preset: full forwards timed")
    p.add_argument(
        "--em2-paper-sample", type=int, default=100, help="paper EM2: cached pairs timed"
    )
    p.add_argument("--arch", nargs="*", default=list(ARCHS), choices=ARCHS)
    p.add_argument("--preset", nargs="*", default=list(PRESETS), choices=PRESETS)
    p.add_argument("--repeat", type=int, default=3, help="best-of runs (paper full: 1)")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0 = torch's default)")
    p.add_argument("--json", action="store_true", help="print one JSON line per result")
    p.add_argument("--no-emg", dest="emg", action="store_false", help="skip EM-G")
    p.add_argument("--train", action="store_true", help="training throughput and peak memory")
    p.add_argument("--train-sizes", type=int, nargs="+", default=[20_000, 200_000])
    p.add_argument("--train-root", type=Path, default=Path("out/bench_em"))
    p.add_argument("--train-steps", type=int, default=30, help="timed batches per run")
    p.add_argument("--train-batch", type=int, default=64, help="EM1-EM3 batch size")
    p.add_argument("--emg-batch", type=int, default=256, help="EM-G batch size")
    p.add_argument("--train-arch", nargs="+", default=["em1", "emg"], choices=[*ARCHS, "emg"])
    p.add_argument("--train-scenes-per-shard", type=int, default=1,
                   help="scenes per array shard of a new store (ddg generate: 1)")  # fmt: skip
    p.add_argument("--train-baseline", action="store_true",
                   help="also the in-memory store_source path on the smallest store")  # fmt: skip
    p.add_argument("--train-child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.train_child:
        print(json.dumps(train_child(json.loads(args.train_child))))
        return
    if args.train:
        bench_train(args)
        return
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, CPU")
    if args.emg:
        _print(bench_emg(args), args.json)
    for preset in args.preset:
        for arch in args.arch:
            _print(bench(arch, preset, args), args.json)


if __name__ == "__main__":
    main()
