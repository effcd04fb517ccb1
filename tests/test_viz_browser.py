"""The viser app in a real browser (headless Debian chromium via Python playwright).

Run: ``.venv/bin/pytest tests/test_viz_browser.py -m browser``. Screenshots of failures go to
``test-artifacts/``.
"""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path

import numpy as np
import pytest

from ddg_viz import App, Layout
from ddg_viz._layout import PANELS

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]


def wait_for(cond, timeout: float = 15.0, what: str = "condition") -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from test_viz_session import free_port, target_em

    from ddg_viz._demo_store import build_demo_store

    demo_store = tmp_path_factory.mktemp("vizb") / "store"
    build_demo_store(demo_store, n_scenes=2, n_grasps=8, n_views=2)
    a = App(
        demo_store, None, Layout(name="all", open=PANELS), port=free_port(), scorers=[target_em()]
    )
    yield a
    a.stop()


@pytest.fixture
def open_page(browser, app):
    pages = []

    def make():
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        before = set(app.sessions)
        page.goto(f"http://127.0.0.1:{app.server.get_port()}")
        page.get_by_role("button", name="Open scene").wait_for(timeout=30_000)  # connected
        wait_for(lambda: set(app.sessions) - before, what="the page's session")
        pages.append(page)
        return page, app.sessions[max(set(app.sessions) - before)]

    try:
        yield make
    finally:
        for page in pages:
            page.close()


@contextlib.contextmanager
def screenshots_on_failure(name: str, *pages):
    """Save each page's screenshot under test-artifacts/ when the block fails."""
    try:
        yield
    except BaseException:
        ARTIFACTS.mkdir(exist_ok=True)
        for k, page in enumerate(pages):
            page.screenshot(path=str(ARTIFACTS / f"{name}-{k}.png"))
        raise


def pick(page, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).click()
    page.get_by_role("option", name=option).first.click()


def canvas_is_drawn(page) -> bool:
    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.float64)
    background = np.median(img.reshape(-1, 3), axis=0)
    differs = np.abs(img - background).sum(axis=2) > 30
    return differs.mean() > 0.01 and img.std() > 5


def test_open_rank_replay_tune_in_browser(open_page):
    page, s = open_page()
    with screenshots_on_failure("flow", page):
        flow(page, s)


def flow(page, s) -> None:
    page.get_by_role("button", name="Open scene").click()
    wait_for(lambda: s.bundle is not None, what="the scene to open")
    time.sleep(1.0)  # let the software renderer draw the new layers
    assert canvas_is_drawn(page), "the 3D canvas looks blank"

    pick(page, "Ranker", "test EM")
    wait_for(lambda: s.ranking.scorer == "test EM", what="re-ranking with the EM")

    label = page.get_by_label("Candidate", exact=True)
    label.click()
    page.get_by_role("option").first.click()
    wait_for(lambda: s.selected is not None, what="a candidate selection")
    replay = s.panels["replay"]
    if replay.recording is None:  # collided grasps have no recording: take another
        i = next(k for k, o in enumerate(s.candidates.outcome) if o != "collided")
        s.select_candidate(i)
    page.get_by_role("button", name="Play / pause").click()
    wait_for(lambda: replay.frame > 0, what="the replay to advance")

    page.get_by_role("button", name="Run", exact=True).click()
    wait_for(lambda: "tune GA1" in s.events, timeout=30, what="GA1 to finish")
    assert s.panels["tune"].iterates[-1][1] >= s.panels["tune"].iterates[0][1]


def test_two_pages_keep_independent_selections(open_page):
    (p1, s1), (p2, s2) = open_page(), open_page()
    with screenshots_on_failure("two-pages", p1, p2):
        two_pages(p1, s1, p2, s2)


def two_pages(p1, s1, p2, s2) -> None:
    p1.get_by_role("button", name="Open scene").click()
    wait_for(lambda: s1.bundle is not None, what="page 1's scene")
    assert s2.bundle is None
    second = s1.panels["browse"].gui_scenes.options[1]
    pick(p2, "Scene", second)
    wait_for(lambda: s2.bundle is not None, what="page 2's scene")
    assert s1.bundle.scene_id != s2.bundle.scene_id
