"""Reliability of the viewer: a broken scene in the store, and eight browser pages at once each
running a scripted session (open, filter, replay, re-rank, tune) for minutes.

The soak's length is ``DDG_SOAK_S`` seconds (default 300, the issue's five minutes). The pages'
scripted sessions run server-side through the sessions' own methods (as their widgets' callbacks
do), while the browser pages stay connected, receive every update and have their tabs clicked.
On this project's 2-core machine eight software-WebGL pages draw a frame every few seconds, so
a click (which waits for a drawn frame) can take tens of seconds: clicks are counted, not timed.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
import traceback

import numpy as np
import pytest
from test_viz_session import free_port

from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA

SOAK_S = float(os.environ.get("DDG_SOAK_S", "300"))
PAGES = 8

needs_demo = pytest.mark.skipif(
    not (DEMO_DATA / "meta" / "info.json").is_file(), reason=f"no demo store at {DEMO_DATA}"
)


@needs_demo
def test_a_broken_scene_is_a_message_and_the_rest_keeps_working(tmp_path):
    root = tmp_path / "store"
    shutil.copytree(DEMO_DATA, root)
    scenes = sorted(p for p in (root / "arrays").iterdir())
    shutil.rmtree(scenes[0] / "depth")  # one scene's depth images are gone
    a = App(root, "ddg/em/checkpoints", "browse", port=free_port())
    try:
        s = a.session_for_test()
        ids = s.panels["browse"].scene_ids
        shard = scenes[0].name.removesuffix(".zarr")
        t = a.dataset.query.sql("scenes", lambda src: f"SELECT scene_id, array_shard FROM {src}")
        broken = next(r["scene_id"] for r in t.to_pylist() if r["array_shard"] == shard)
        assert broken in ids
        s.guard("Open scene", s.open_scene, broken)
        assert s.notices and s.notices[-1].error and "Open scene failed" in s.notices[-1].title
        assert s.bundle is None or s.bundle.scene_id != broken
        good = next(i for i in ids if i != broken)
        s.open_scene(good)
        assert s.bundle.scene_id == good and len(s.panels["gm"].shown) > 0
    finally:
        a.stop()


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


class _Errors(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.records: list[str] = []

    def emit(self, record) -> None:
        self.records.append(f"{record.name}: {record.getMessage()}")


def _script(s, k: int, stop, log: list) -> None:
    """One page's session, over and over: filter, open a row of its own scene (the trial
    plays), re-rank, tune GA1 on the EM, until ``stop`` is set. Its scene differs by page."""
    browse = s.panels["browse"]
    scenes = list(browse.scene_ids)
    mine = scenes[k % len(scenes)]
    rankers = [n for n in ("GM likelihood", "emg", "em1_lite") if n in s.app.scorer_names()]
    outcomes = ("success", "failure")
    n = 0
    while not stop.is_set():
        browse.set_filters({"outcome": outcomes[n % 2], "object_id": mine.split("-")[0]})
        rows = [r for r in browse.gui_rows.options if r in browse.row_ids]
        if rows:
            browse.open_row(rows[n % len(rows)])
        else:
            s.open_scene(mine)
        assert s.bundle.scene_id == mine, (k, s.bundle.scene_id, mine)
        s.rerank(rankers[n % len(rankers)])
        # the soak checks that pages keep their own state, not latency (bench_viz_browse times
        # that): with eight scripts tuning on two cores a 0.4 s replay job has taken over 60 s
        s.panels["replay"].wait(180)
        if "emg" in rankers:
            s.rerank("emg")
            s.panels["tune"].run(animate_s=0.0)
        log.append((k, n, mine, s.bundle.scene_id))
        n += 1
        stop.wait(2.0)  # a person reads the page between steps


@pytest.mark.browser
@needs_demo
def test_eight_pages_at_once_for_minutes_keep_their_own_state(tmp_path):
    import threading

    pw = pytest.importorskip("playwright.sync_api")
    from test_viz_browser import ARGS, CHROMIUM, wait_for

    if not CHROMIUM.exists():
        pytest.skip("needs Debian chromium at /usr/bin/chromium")
    errors = _Errors()
    logging.getLogger().addHandler(errors)
    a = App(DEMO_DATA, "ddg/em/checkpoints", "browse", port=free_port(), record_dir=tmp_path)
    stop = threading.Event()
    log: list = []
    failures: list = []
    try:
        with pw.sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
            pages = []
            for _ in range(PAGES):
                page = b.new_page(viewport={"width": 800, "height": 560})
                page.set_default_timeout(120_000)
                page.goto(f"http://127.0.0.1:{a.server.get_port()}")
                pages.append(page)
            t_open = time.monotonic()
            wait_for(lambda: len(a.sessions) == PAGES, 300, "eight sessions")
            wait_for(lambda: all(s.bundle is not None for s in a.sessions.values()), 180, "scenes")
            sessions = sorted(a.sessions.values(), key=lambda s: s.client_id)
            print(f"soak: {PAGES} pages open with a scene in {time.monotonic() - t_open:.0f} s")

            def run(s, k):
                try:
                    _script(s, k, stop, log)
                except BaseException as exc:  # noqa: BLE001 - reported below
                    failures.append((k, repr(exc), traceback.format_exc()[-2000:]))

            threads = [
                threading.Thread(target=run, args=(s, k), daemon=True)
                for k, s in enumerate(sessions)
            ]
            for t in threads:
                t.start()
            t0 = time.monotonic()
            rss = []
            tabs = ("Browse", "Scene", "Compare", "Replay", "Tune")
            j = 0
            clicks, slow = 0, 0
            while time.monotonic() - t0 < SOAK_S and not failures:
                page = pages[j % PAGES]  # the pages are used too: their tabs are clicked
                try:
                    page.get_by_role("tab", name=tabs[j % len(tabs)]).click(timeout=20_000)
                    clicks += 1
                except pw.TimeoutError:  # eight software-WebGL pages share two cores here
                    slow += 1
                j += 1
                rss.append(_rss_mb())
                time.sleep(1.0)
                assert len(a.sessions) == PAGES  # no page dropped its connection
            stop.set()
            for t in threads:
                t.join(timeout=180)
            for page in pages:  # every page's script still runs once the load stops
                page.wait_for_function("true", timeout=90_000)
            b.close()
        assert not failures, failures
        done = {k for k, *_ in log}
        assert done == set(range(PAGES)), f"pages that never finished a cycle: {done}"
        assert all(scene == mine for _, _, mine, scene in log)  # each page kept its own scene
        assert not [n for s in sessions for n in s.notices if n.error]
        assert not errors.records, errors.records[:5]
        warm = float(np.median(rss[: max(3, len(rss) // 5)]))
        assert max(rss) < warm + 600, f"server memory grew from {warm:.0f} MB to {max(rss):.0f}"
        print(
            f"soak: {len(log)} cycles on {PAGES} pages in {SOAK_S:.0f} s, "
            f"server RSS {warm:.0f} → {rss[-1]:.0f} MB (max {max(rss):.0f}); "
            f"{clicks} tab clicks answered in 20 s, {slow} slower"
        )
    finally:
        stop.set()
        logging.getLogger().removeHandler(errors)
        a.stop()
