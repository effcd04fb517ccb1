"""Benchmark of ``ddg record``: time and .rrd size for a 100-grasp scene, and send_columns vs rows.

(a) ``record_scene`` on the store scene with the most recorded trial frames (the demo store's
    largest; every demo scene has 100 GM1 grasps): wall time and file size, scene + 100
    candidates + ranking + every stored trial, as written today (the best 10 ranks in full,
    the rest as skeletons and key frames) and in full (``full=None``: every candidate a hand
    mesh and every trial frame, the former default), in the same run. Goals (issue #18):
    <= 10 MB and <= 3 s.
(b) The same scene's trials alone, logged twice into separate files in this run: column-wise
    (``log_trial``, ``rr.send_columns``) and the row-wise baseline (``log_trial_per_frame``,
    one ``rec.log`` per entity and frame). Reported: the baseline / columnar time ratio and
    both file sizes. Goal: ratio >= 5.

Run: ``RERUN_TELEMETRY_ENABLED=false .venv/bin/python benchmarks/bench_record.py
[--data data/demo] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

import rerun as rr  # noqa: E402

from ddg.data import Dataset  # noqa: E402
from ddg.hands import load_hand  # noqa: E402
from ddg.record import FULL_MESHES, log_trial, log_trial_per_frame, record_scene  # noqa: E402

GOAL_RATIO = 5.0
GOAL_MB, GOAL_S = 10.0, 3.0


def _largest_scene(ds: Dataset) -> str:
    t = ds.grasps(columns=["scene_id", "rec_frames"])
    frames: dict[str, int] = {}
    for sid, f in zip(
        t.column("scene_id").to_pylist(), t.column("rec_frames").to_pylist(), strict=True
    ):
        frames[sid] = frames.get(sid, 0) + int(f or 0)
    return max(frames, key=frames.get)


def _trials(ds: Dataset, scene_id: str) -> list:
    t = ds.grasps(f"scene_id = '{scene_id}'", columns=["grasp_id", "outcome", "rec_frames"])
    out = []
    for gid, outcome, f in zip(*(t.column(c).to_pylist() for c in t.column_names), strict=True):
        if f:
            out.append((ds.grasp_arrays(gid)["recording"], outcome))
    return out


def _log_all(fn, hand, trials, path: Path) -> float:
    t0 = time.perf_counter()
    rec = rr.RecordingStream("ddg-bench")
    rec.save(path)
    for k, (recording, outcome) in enumerate(trials):
        fn(rec, hand, recording, f"world/trials/rank_{k:02d}", outcome=outcome)
    rec.flush()
    rec.disconnect()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("data/demo"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    ds = Dataset.open(args.data)
    sid = _largest_scene(ds)
    hand = load_hand(ds.info["hand"]["name"])
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        got = {}
        for label, full in (("today", FULL_MESHES), ("all in full", None)):
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                s = record_scene(tmp / "scene.rrd", ds, sid, full=full)
                times.append(time.perf_counter() - t0)
            got[label] = (min(times), s.bytes)
            print(f"(a) record_scene {sid} ({label}): {s.n_candidates} candidates, "
                  f"{s.n_trials} trials, {s.n_views} views: best {min(times):.2f} s of "
                  f"{args.repeat}, {s.bytes / 1e6:.1f} MB")  # fmt: skip
        (t_new, b_new), (t_old, b_old) = got["today"], got["all in full"]
        print(f"    today vs all in full: {b_old / b_new:.1f}x smaller, {t_old / t_new:.1f}x "
              f"faster (goals: <= {GOAL_MB:.0f} MB, <= {GOAL_S:.0f} s)")  # fmt: skip
        trials = _trials(ds, sid)
        frames = sum(r.n_frames for r, _ in trials)
        cols = min(_log_all(log_trial, hand, trials, tmp / "c.rrd") for _ in range(args.repeat))
        rows = min(
            _log_all(log_trial_per_frame, hand, trials, tmp / "r.rrd") for _ in range(args.repeat)
        )
        size_c, size_r = (tmp / "c.rrd").stat().st_size, (tmp / "r.rrd").stat().st_size
        print(f"(b) {len(trials)} trials, {frames} frames: send_columns {cols:.2f} s "
              f"({size_c / 1e6:.1f} MB), per-frame rr.log {rows:.2f} s ({size_r / 1e6:.1f} MB); "
              f"ratio {rows / cols:.1f}x (goal >= {GOAL_RATIO})")  # fmt: skip


if __name__ == "__main__":
    main()
