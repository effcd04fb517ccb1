"""Server-side speed of the viser app (issue targets in brackets).

scene open → all layers sent (≤ 1 s), re-rank of a scene's candidates by an (untrained) EM1
lite checkpoint and by GM likelihood (≤ 0.5 s), replay updates per second (≥ 20), a Browse
filter on the 2.4M-row benchmark store (≤ 0.2 s); GA1 through ``ddg.opt`` is reported too.

    .venv/bin/python benchmarks/bench_viz.py [--store out/bench_store]
"""

from __future__ import annotations

import argparse
import socket
import statistics
import tempfile
import time
from pathlib import Path

from ddg_viz import App
from ddg_viz._demo_store import build_demo_store


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _em(folder: Path) -> str:
    """An untrained EM1 lite checkpoint in ``folder`` (the real ranker path); returns its name."""
    from ddg.em import EMConfig, build_model, save_checkpoint
    from ddg.hands import load_hand

    config = EMConfig.for_hand(load_hand("dlr2"), arch="em1", preset="lite")
    return save_checkpoint(folder / "em1_lite", build_model(config), config).stem


def bench_scene(n_scenes: int = 4) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "store"
        ids = build_demo_store(root, n_scenes=n_scenes, n_grasps=40, n_views=3)
        em = _em(Path(tmp))
        app = App(root, tmp, "browse", port=_port())
        try:
            s = app.session_for_test()
            opens, ups, tunes = [], [], []
            ranks = {"em_cold": [], "em_warm": [], "gm": []}
            for sid in ids:
                app.bundles = type(app.bundles)()  # cold: arrays, mesh and cloud read again
                t = time.perf_counter()
                s.open_scene(sid)
                app.server.flush()
                opens.append(time.perf_counter() - t)
                for kind, name in (("em_cold", em), ("em_warm", em), ("gm", "GM likelihood")):
                    t = time.perf_counter()  # cold: one EM image pass per view, then cached
                    s.rerank(name)
                    app.server.flush()
                    ranks[kind].append(time.perf_counter() - t)
                s.rerank(em)
                t = time.perf_counter()
                s.panels["tune"].run(animate_s=0.0)
                tunes.append(time.perf_counter() - t)
                i = next(k for k, o in enumerate(s.candidates.outcome) if o != "collided")
                s.select_candidate(i)
                r = s.panels["replay"]
                n = 100
                t = time.perf_counter()
                for k in range(n):
                    r.show_frame(k % r.recording.n_frames)
                app.server.flush()
                ups.append(n / (time.perf_counter() - t))
            return {
                "scene_open_s": max(opens),
                "scene_open_median_s": statistics.median(opens),
                **{f"rerank_{k}_s": max(v) for k, v in ranks.items()},
                "replay_updates_per_s": min(ups),
                "tune_ga1_s": max(tunes),
            }
        finally:
            app.stop()


def bench_demo(data: Path, em: Path, n_scenes: int = 8) -> dict:
    """The same scene-open and re-rank figures on a real store (default: the bundled demo data,
    20 views and 100 GM1 candidates per scene) with a real checkpoint (default: the shipped EM).
    Each scene is opened cold (bundle cache emptied) under GM ranking, then re-ranked by the EM
    (cold: one image pass per view the candidates use), then again (warm)."""
    from ddg.data import Dataset

    with Dataset.open(data) as ds:
        ids = ds.scenes(columns=["scene_id"]).column("scene_id").to_pylist()[:n_scenes]
    app = App(data, em, "browse", port=_port())
    try:
        s = app.session_for_test()
        name = next(n for n in app.scorer_names() if n != "GM likelihood" and "stored" not in n)
        out = {"open": [], "em_cold": [], "em_warm": []}
        for sid in ids:
            app.bundles = type(app.bundles)()
            s.rerank("GM likelihood")
            for kind in ("open", "em_cold", "em_warm"):
                t = time.perf_counter()
                s.open_scene(sid) if kind == "open" else s.rerank(name)
                app.server.flush()
                out[kind].append(time.perf_counter() - t)
        return {
            "demo_scene_open_s": max(out["open"]),
            "demo_rerank_em_cold_s": max(out["em_cold"]),
            "demo_rerank_em_warm_s": max(out["em_warm"]),
        }
    finally:
        app.stop()


def bench_browse(store: Path) -> dict:
    app = App(store, None, "browse", port=_port())
    try:
        br = app.session_for_test().panels["browse"]
        times = {}
        for label, f in (
            ("none", {}),
            ("class+outcome", {"class": "mug", "outcome": "failure"}),
            ("cause+type", {"cause": "dropped_in_lift", "grasp_type_name": "pinch"}),
            ("object contains", {"object_id": "bottle_01"}),
            ("page 40", {"split": "train"}),
        ):
            br.filters = f
            br.page = 40 if label == "page 40" else 0
            times[label] = min(br.refresh() for _ in range(3))
        return {"browse_filter_s": max(times.values()), "per_filter_s": times}
    finally:
        app.stop()


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--store", default="out/bench_store", help="the 2.4M-row benchmark store")
    p.add_argument("--data", default="data/demo", help="a real store for the demo figures")
    p.add_argument("--em", default="ddg/em/checkpoints", help="checkpoint file or directory")
    a = p.parse_args()
    out = bench_scene()
    if Path(a.data).is_dir():
        out.update(bench_demo(Path(a.data), Path(a.em)))
    if Path(a.store).is_dir():
        out.update(bench_browse(Path(a.store)))
    for k, v in out.items():
        print(f"{k:24s} {v if isinstance(v, dict) else round(v, 4)}")


if __name__ == "__main__":
    main()
