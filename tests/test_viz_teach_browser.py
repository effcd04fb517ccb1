"""Teach in a real page (headless Debian chromium): a demonstration authored on a training
object from the open hand, tested, saved, a GM1 learned from it, and its proposals on a test
object, whose top grasp is simulated and reported."""

from __future__ import annotations

import numpy as np
import pytest
from test_viz_browser import (  # noqa: F401 - fixtures
    CHROMIUM,
    browser,
    open_page,
    pick,
    screenshots_on_failure,
    text_input,
    wait_for,
)
from test_viz_teach import (  # noqa: F401 - app
    SHADOW_GRASPS,
    TEST_SCENE,
    TRAIN_SCENE,
    app,
    good_grasp,
)

from ddg.sim import simulate

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
]


def _open_scene(page, s, scene_id: str) -> None:
    page.get_by_role("tab", name="Browse").click()
    if not page.get_by_label("Scene", exact=True).is_visible():
        page.get_by_text("Open by id").first.click()
    option = next(o for o in s.panels["browse"].gui_scenes.options if scene_id in o)
    pick(page, "Scene", option)
    wait_for(lambda: s.bundle is not None and s.bundle.scene_id == scene_id, 90, scene_id)


def _learn_and_propose(page, s, t) -> None:
    """Learn GM1 from the saved demonstrations, open the test scene and propose on it."""
    page.get_by_role("button", name="Learn GM1 from the saved demonstrations").click()
    wait_for(lambda: t.gm is not None and "learned" in t.gui_status.content, 180, "GM1")
    _open_scene(page, s, TEST_SCENE)
    page.get_by_role("tab", name="Teach").click()
    page.get_by_role("button", name="Propose on the object").click()
    wait_for(lambda: "proposed" in t.gui_status.content, 180, "the proposals")


def test_author_a_demonstration_in_the_page_learn_and_propose(open_page):  # noqa: F811
    g = good_grasp()
    page, s = open_page()
    t = s.panels["teach"]
    with screenshots_on_failure("teach", page):
        _open_scene(page, s, TRAIN_SCENE)
        page.get_by_role("tab", name="Teach").click()
        page.get_by_role("button", name="Start: open hand above the object").click()
        wait_for(lambda: t.grasp is not None, 30, "the open hand")
        box = text_input(page, "Grasp (7 + D numbers)")
        box.fill(", ".join(f"{v}" for v in g))
        box.press("Enter")
        wait_for(lambda: np.allclose(t.grasp[:3], g[:3], atol=1e-4), 30, "the typed grasp")
        page.get_by_role("button", name="Test in simulation").click()
        wait_for(lambda: "trial: **success**" in t.gui_status.content, 120, "a successful test")
        name = text_input(page, "Name")
        name.fill("page_demo")
        name.press("Enter")
        wait_for(lambda: t.gui_name.value == "page_demo", 30, "the name")
        page.get_by_role("button", name="Save demonstration").click()
        wait_for(lambda: (t.demo_dir() / "page_demo.npz").is_file()
                 and "saved" in t.gui_status.content, 120, "the saved file")  # fmt: skip
        _learn_and_propose(page, s, t)
    c = s.candidates
    assert c.source == "taught GM1 live" and len(c) > 0
    top = int(s.top(1)[0])
    result = simulate(s.bundle.scene, c.waypoints[top])
    print(f"page-taught GM1's top grasp on {TEST_SCENE}: {result.outcome} ({result.cause})")


def test_teach_the_shadow_hand_in_the_page(open_page):  # noqa: F811
    """The new-hand path in a page: pick Shadow, author two demonstrations by typing grasps,
    test and save each, learn GM1, propose on a test object and simulate the top proposal."""
    pytest.importorskip("gymnasium_robotics", reason="the shadow extra: pip install ddg[shadow]")
    page, s = open_page()
    t = s.panels["teach"]
    with screenshots_on_failure("teach-shadow", page):
        for k, (sid, text) in enumerate(SHADOW_GRASPS):
            _open_scene(page, s, sid)
            page.get_by_role("tab", name="Teach").click()
            if t.hand_key != "shadow":
                pick(page, "Hand", "shadow", exact=True)
                wait_for(lambda: t.hand_key == "shadow" and t.grasp is not None, 60, "Shadow")
            box = text_input(page, "Grasp (7 + D numbers)")
            box.fill(text)
            box.press("Enter")
            first = float(text.split(",")[0])
            wait_for(lambda: abs(t.grasp[0] - first) < 1e-4, 30, "the typed grasp")  # noqa: B023
            page.get_by_role("button", name="Test in simulation").click()
            wait_for(lambda: "trial: **success**" in t.gui_status.content, 120, f"test on {sid}")
            name = text_input(page, "Name")
            name.fill(f"page_shadow_{k}")
            name.press("Enter")
            wait_for(lambda: t.gui_name.value == f"page_shadow_{k}", 30, "the name")  # noqa: B023
            page.get_by_role("button", name="Save demonstration").click()
            wait_for(lambda: "saved" in t.gui_status.content, 120, "the saved file")
        _learn_and_propose(page, s, t)
        page.get_by_role("button", name="Simulate the shown proposal").click()
        wait_for(lambda: "proposal 1 on" in t.gui_status.content, 180, "the top proposal's trial")
    print(f"page-taught Shadow GM1's top grasp on {TEST_SCENE}: {t.sim_result}")
