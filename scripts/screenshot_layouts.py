"""Screenshots of the viewer in each layout, on the bundled demo data with the shipped EM.

Starts ``ddg_viz.App`` per layout, opens a page in headless Debian chromium (playwright), opens a
scene and does what the layout is for: ``browse`` lists the store, ``compare-ranking`` re-ranks
with the EM, ``debug-failure`` selects GM1's best-ranked failed grasp among the top k and shows
its replay, ``tune`` runs GA1 on the EM's top grasp. Writes ``docs/viz_<layout>.png``.

    .venv/bin/python scripts/screenshot_layouts.py [--scene mug_021-0] [--out docs]
"""

from __future__ import annotations

import argparse
import socket
import time
from pathlib import Path

from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA, EM_CHECKPOINTS

LAYOUTS = ("browse", "compare-ranking", "debug-failure", "tune")
CHROMIUM = "/usr/bin/chromium"


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(cond, timeout=60.0, what="condition"):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.05)


def shoot(browser, layout: str, scene: str, out: Path) -> Path:
    app = App(DEMO_DATA, EM_CHECKPOINTS, layout, port=_port())
    try:
        page = browser.new_page(viewport={"width": 1440, "height": 900})
        before = set(app.sessions)
        page.goto(f"http://127.0.0.1:{app.server.get_port()}")
        _wait(lambda: set(app.sessions) - before, what="the page's session (connected)")
        s = app.sessions[max(set(app.sessions) - before)]
        s.open_scene(scene)
        em = next((n for n in app.scorer_names() if n.startswith("em")), None)
        if em and layout in ("compare-ranking", "tune"):
            s.rerank(em)
        if layout == "debug-failure":
            order = list(s.top())  # the layout's top k, as the Candidate dropdown lists them
            failed = [i for i in order if s.candidates.outcome[i] == "failure"]
            s.select_candidate(int(failed[0] if failed else order[0]))
            replay = s.panels["replay"]
            if replay.recording is not None:
                replay.show_frame(int(0.8 * (replay.recording.n_frames - 1)))
        elif layout == "tune":
            s.select_candidate(int(s.top(1)[0]))
            s.panels["tune"].run(animate_s=0.0)
        time.sleep(3.0)  # the software renderer draws the new layers
        for close in page.locator("button.mantine-Notification-closeButton").all():
            close.click()  # the browser's "software WebGL" notice would cover the scene
        time.sleep(0.5)
        path = out / f"viz_{layout}.png"
        page.screenshot(path=str(path))
        page.close()
        return path
    finally:
        app.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="mug_021-0")
    ap.add_argument("--out", type=Path, default=Path("docs"))
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM, args=["--headless", "--no-sandbox", "--disable-gpu"]
        )
        for layout in LAYOUTS:
            print(shoot(browser, layout, args.scene, args.out))
        browser.close()


if __name__ == "__main__":
    main()
