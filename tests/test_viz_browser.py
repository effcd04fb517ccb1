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
    """The app on the bundled demo store, with an untrained EM1 lite checkpoint to rank with."""
    from test_viz_session import demo_data_or_skip, free_port, save_lite_checkpoint

    from ddg_viz._defaults import DEMO_DATA

    demo_data_or_skip()
    em_dir = tmp_path_factory.mktemp("vizb-em")
    save_lite_checkpoint(em_dir)
    a = App(DEMO_DATA, em_dir, Layout(name="all", open=PANELS), port=free_port())
    yield a
    a.stop()


@pytest.fixture
def open_page(browser, app):
    pages = []

    def make():
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        before = set(app.sessions)
        page.goto(f"http://127.0.0.1:{app.server.get_port()}")
        page.set_default_timeout(120_000)  # a shared 2-core machine renders slowly
        page.get_by_role("tab", name="Browse").wait_for(timeout=60_000)  # connected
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


def pick(page, label: str, option: str, exact: bool = False) -> None:
    page.get_by_label(label, exact=True).click()
    page.get_by_role("option", name=option, exact=exact).first.click()


def text_input(page, label: str):
    """A viser text field by its label (its <label for> names no input id)."""
    return page.locator(f'xpath=//label[normalize-space()="{label}"]/../../..//input').first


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
    wait_for(lambda: s.bundle is not None, 60, what="the first scene to open by itself")
    assert f"open {s.bundle.scene_id}" in s.events
    time.sleep(1.0)  # let the software renderer draw the new layers
    assert canvas_is_drawn(page), "the 3D canvas looks blank"

    gm_scores = s.ranking.scores
    page.get_by_role("tab", name="Compare").click()
    pick(page, "Ranker", "em1_lite")
    wait_for(lambda: s.ranking.scorer == "em1_lite", timeout=60, what="re-ranking with the EM")
    assert s.ranking.scores is not gm_scores and np.all(
        (s.ranking.scores > 0) & (s.ranking.scores < 1)
    )

    page.get_by_role("tab", name="Scene").click()
    page.get_by_label("Candidate", exact=True).click()
    page.get_by_role("option").nth(1).click()  # [0] is the placeholder
    wait_for(lambda: s.selected is not None, what="a candidate selection")
    replay = s.panels["replay"]
    if replay.recording is None:  # collided grasps have no recording: take another
        i = next(k for k, o in enumerate(s.candidates.outcome) if o != "collided")
        s.select_candidate(i)
    assert replay.recording is not None and replay.frame == 0
    page.get_by_role("tab", name="Replay").click()
    page.get_by_role("button", name="Play / pause").click()
    wait_for(lambda: replay.frame > 0, 60, what="the replay to advance")

    tune = s.panels["tune"]
    assert tune.result is None
    page.get_by_role("tab", name="Tune").click()
    page.get_by_role("button", name="Run", exact=True).click()
    wait_for(lambda: "tune GA1" in s.events, timeout=120, what="GA1 (ddg.opt) to finish")
    res = tune.result
    assert res.method == "ga1" and res.n_iterations == 50 and tune.start == s.selected
    assert res.score >= res.start_score - 1e-6 and len(tune.gui_plot.data[1]) == 51
    np.testing.assert_allclose(tune.path_world[0], s.candidates.waypoints[s.selected], atol=1e-9)


def test_two_pages_keep_independent_selections(open_page):
    (p1, s1), (p2, s2) = open_page(), open_page()
    with screenshots_on_failure("two-pages", p1, p2):
        two_pages(p1, s1, p2, s2)


def two_pages(p1, s1, p2, s2) -> None:
    wait_for(lambda: s1.bundle is not None and s2.bundle is not None, 60, what="both scenes")
    first = s1.bundle.scene_id
    other = next(o for o in s2.panels["browse"].gui_scenes.options[1:] if first not in o)
    p2.get_by_role("tab", name="Browse").click()
    if not p2.get_by_label("Scene", exact=True).is_visible():
        p2.get_by_text("Open by id").first.click()  # the folder with the Scene list
    pick(p2, "Scene", other)
    wait_for(lambda: s2.bundle.scene_id != first, 60, what="page 2's own scene")
    assert s1.bundle.scene_id == first  # page 1 did not follow
