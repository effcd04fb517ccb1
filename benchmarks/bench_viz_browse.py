"""The Browse workspace in real headless chromium on a 2.4M-grasp store (issue #14 targets).

The store (built once at ``--root``, then reused) is the bundled demo store (8 scenes with real
views, clouds, GM1 grasps, outcomes and trial recordings, so a row pick can replay) plus
2,398,239 synthetic grasp rows in 20,000 scenes written through ``DatasetWriter.write_batch``
exactly as ``bench_store.py`` makes them (trajectories, no views), then ``compact``-ed: one
real store of about 2.4M grasps whose index is what a paper-scale store's index looks like.

Timed in the browser (a real page, its websocket, its DOM), from the moment the page receives
the press on the option (its ``pointerdown``) — what a user waits. Playwright's ``click()`` first
waits for the option to hold still over two animation frames, about a second on a page that
replays in software WebGL; that figure is printed too, from the ``click()`` call:

(a) a filter change (the Outcome dropdown picked) until the table's new totals are on screen —
    target ≤ 1 s; baseline: the same page + totals queries run bare in DuckDB in this process
    (with DuckDB's Parquet footer cache on, as ddg's queries run);
(b) a row pick (the Row dropdown) until the replay is playing, its frame advanced, the header
    names the grasp and the canvas drew its next frame — target ≤ 2 s, for a row of another
    scene and of the open one; baseline: ``Dataset.grasp_arrays`` of that grasp (the store read
    a replay needs).

    .venv/bin/python benchmarks/bench_viz_browse.py [--root out/bench_viz_browse] [--repeat 5]
"""

from __future__ import annotations

import argparse
import shutil
import socket
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync"]
SYNTHETIC_SCENES = 20_000
PER_SHARD = 1_000
ONE_FRAME = "() => new Promise(r => requestAnimationFrame(() => r(true)))"
"""Resolves once the page has drawn its next frame (the canvas is responsive again)."""


def build(root: Path) -> None:
    """The demo store copied to ``root``, plus the synthetic batches, compacted."""
    from ddg.data import DatasetWriter, compact
    from ddg.data._synthetic import synthetic_batch
    from ddg_viz._defaults import DEMO_DATA

    t0 = time.perf_counter()
    shutil.copytree(DEMO_DATA, root)
    w = DatasetWriter(root, orphan_age_s=0)
    for first in range(0, SYNTHETIC_SCENES, PER_SHARD):
        w.write_batch(*synthetic_batch(first, PER_SHARD, seed=0))
        print(f"  wrote synthetic scenes {first}..{first + PER_SHARD - 1}", flush=True)
    w.close()
    (root / "index" / "merged").mkdir(exist_ok=True)  # git keeps no empty folder: demo lacks it
    merged = compact(root, target_rows=1_000_000)
    print(
        f"built {root} in {time.perf_counter() - t0:.0f} s "
        f"({merged['before']} → {merged['after']} index files)",
        flush=True,
    )


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout: float = 30.0, what: str = "condition") -> None:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.005)


INPUT_CLOCK = (
    "document.addEventListener('pointerdown', () => { window.__ddgDown = Date.now(); }, true)"
)
"""Init script: the page notes the wall-clock time (ms) of each pointer press as it receives it."""


class Pick:
    """Open a dropdown and click one of its options, timed both ways (module doc): from the
    press as the page received it, and from Playwright's ``click()`` call."""

    def __init__(self, page, label: str, option: str) -> None:
        self.page = page
        page.get_by_label(label, exact=True).click()
        opt = page.get_by_role("option", name=option, exact=True).first
        opt.wait_for()
        page.evaluate("() => { window.__ddgDown = null; }")
        self.t_call = time.perf_counter()
        opt.click()

    def done(self) -> tuple[float, float]:
        """(s since the page received the press, s since the click() call), taken now."""
        wall, t = time.time(), time.perf_counter()
        down = self.page.evaluate("() => window.__ddgDown")
        if down is None:
            raise AssertionError("the page recorded no pointerdown for the pick")
        return wall - down / 1000.0, t - self.t_call


def text_input(page, label: str):
    """A viser text field by its label (its <label for> names no input id)."""
    return page.locator(f'xpath=//label[normalize-space()="{label}"]/../../..//input').first


def report(
    name: str, timed: list[tuple[float, float]], goal: float, base: float, base_name: str
) -> None:
    times = [a for a, _ in timed]
    t = statistics.median(times)
    ok = "ok" if max(times) <= goal else "OVER"
    print(
        f"{name:<44} median {t * 1000:7.0f} ms  max {max(times) * 1000:7.0f} ms  "
        f"goal ≤ {goal * 1000:4.0f} ms [{ok}]  baseline ({base_name}) {base * 1000:7.1f} ms  "
        f"→ {t / base:6.1f}× the baseline",
        flush=True,
    )
    calls = [b for _, b in timed]
    print(
        f"    from Playwright's click() call (its stability wait included): median "
        f"{statistics.median(calls) * 1000:.0f} ms, max {max(calls) * 1000:.0f} ms",
        flush=True,
    )


def bare_duckdb(files: list[str], outcome: str) -> float:
    """The same totals + first-page queries straight in DuckDB (no ddg, no viser, no browser)."""
    import duckdb

    from ddg.data._index import _FOOTER_CACHE

    con = duckdb.connect()
    con.execute(_FOOTER_CACHE)  # as ddg's index queries run
    src = "read_parquet([" + ", ".join(f"'{f}'" for f in files) + "])"
    cond = f"outcome = '{outcome}'"

    def run():
        con.sql(
            f"SELECT class, outcome, count(*) FROM {src} WHERE {cond} "
            "GROUP BY GROUPING SETS ((class, outcome), ())"
        ).fetchall()
        con.sql(
            f"SELECT grasp_id, scene_id, class, grasp_type_name, outcome, cause, gm_rank, em1 "
            f"FROM {src} WHERE {cond} ORDER BY grasp_id LIMIT 20"
        ).fetchall()

    run()
    out = []
    for _ in range(5):
        t = time.perf_counter()
        run()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=REPO / "out" / "bench_viz_browse")
    ap.add_argument("--repeat", type=int, default=3, help="filter changes per outcome value")
    ap.add_argument("--shot", type=Path, default=None, help="save a screenshot of the page here")
    args = ap.parse_args()
    if (args.root / "meta" / "info.json").is_file():
        print(f"reusing the store at {args.root}")
    else:
        build(args.root)

    from playwright.sync_api import sync_playwright

    from ddg.data import Dataset, browse
    from ddg_viz import App
    from ddg_viz._defaults import DEMO_DATA

    with Dataset.open(args.root) as ds:
        n = ds.count()
        files = ds.query.files("grasps")
        demo = Dataset.open(DEMO_DATA).scenes(columns=["scene_id"]).column(0).to_pylist()
        expect = {}
        for v in ("failure", "success", "collided"):
            r = browse(ds, {"outcome": v}, em_columns=("em1",))
            expect[v] = (r.page.summary(), int(r.page.rows[0]["grasp_id"]))
        sql = (
            "scene_id IN (" + ", ".join(f"'{d}'" for d in demo) + ") AND outcome <> 'collided'"
            " AND gm_rank < 12"
        )
        rows = browse(ds, {"sql": sql}, sort="scene_id").page.rows
        print(f"{n:,} grasp rows in {len(files)} index files; {len(demo)} demo scenes with arrays")
        base_a = bare_duckdb(files, "failure")
        pick_ids = [int(r["grasp_id"]) for r in rows]
        t = []
        for gid in pick_ids[:8]:
            t0 = time.perf_counter()
            ds.grasp_arrays(gid)
            t.append(time.perf_counter() - t0)
        base_b = statistics.median(t)

    app = App(args.root, None, "browse", port=_port())
    app.last_state = {"scene_id": demo[0], "layout": "browse"}  # a new page opens a real scene
    try:
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = b.new_page(viewport={"width": 1440, "height": 900})
            page.add_init_script(INPUT_CLOCK)
            before = set(app.sessions)
            page.goto(f"http://127.0.0.1:{app.server.get_port()}")
            page.get_by_role("tab", name="Browse").click(timeout=60_000)
            wait_for(lambda: set(app.sessions) - before, what="the page's session")
            s = app.sessions[max(set(app.sessions) - before)]
            wait_for(lambda: s.bundle is not None, 60, "the first scene")
            br = s.panels["browse"]

            # (a) filter change → first table page on screen
            times, query = [], []
            for _ in range(args.repeat):
                for v in ("failure", "success", "collided"):
                    summary, gid = expect[v]
                    picked = Pick(page, "Outcome", v)
                    page.locator(f'tr[title="grasp {gid}"]').first.wait_for(timeout=30_000)
                    page.get_by_text(summary).first.wait_for(timeout=30_000)
                    times.append(picked.done())
                    query.append(br.last_query_s)
            report("(a) filter → first table page on screen", times, 1.0, base_a, "bare DuckDB")
            print(
                f"    of which ddg.data.browse (all queries of one filter): median "
                f"{statistics.median(query) * 1000:.0f} ms",
                flush=True,
            )

            # (b) row pick → replay playing (rows of the demo scenes, a new scene each time)
            Pick(page, "Outcome", "(any)")
            page.get_by_text("More filters", exact=False).first.click()
            text_input(page, "SQL filter").fill(sql)
            page.get_by_role("button", name="Apply SQL").click()
            wait_for(lambda: br.filters.get("sql") == sql, what="the SQL filter")
            Pick(page, "Sort by", "scene")
            wait_for(lambda: br.sort == "scene_id" and br.result.page.rows, what="sort by scene")
            replay = s.panels["replay"]
            by_scene, other, same = {}, [], []
            for label in br.row_ids:
                by_scene.setdefault(label.split(" · ")[0].split(". ")[1], []).append(label)
            # each scene's first row (another scene than the open one), then its second row
            # (the scene is open): a row pick opens a new scene half the time
            order = [x for v in by_scene.values() for x in v[:2]]
            open_sid = None
            for label in order[:12]:
                gid = br.row_ids[label]
                sid = label.split(" · ")[0].split(". ")[1]
                picked = Pick(page, "Row", label)
                wait_for(
                    lambda g=gid: (
                        s.selected_grasp_id() == g and replay.playing and replay.frame > 0
                    ),
                    60,
                    f"grasp {gid} replaying",
                )
                # on screen: the header names the grasp and the canvas drew a frame since
                page.get_by_text(f"grasp {gid},").first.wait_for(timeout=60_000)
                page.evaluate(ONE_FRAME)
                (same if sid == open_sid else other).append(picked.done())
                open_sid = sid
            base = "grasp_arrays"
            report("(b) row pick → replay playing, another scene", other, 2.0, base_b, base)
            if same:
                report("(b) row pick → replay playing, same scene", same, 2.0, base_b, base)
            if args.shot:
                page.screenshot(path=str(args.shot))
            b.close()
    finally:
        app.stop()


if __name__ == "__main__" and sys.argv[1:2] == ["--build-only"]:
    build(Path(sys.argv[2]))
elif __name__ == "__main__":
    main()
