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
"""

from __future__ import annotations

import argparse
import json
import time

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
    args = p.parse_args()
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
