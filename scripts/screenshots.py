"""Screenshots of each viewer workspace on the bundled demo data, at 1440×900 and 1024×700, into
docs/screenshots/ (headless Debian chromium through playwright; never `playwright install`).

    MUJOCO_GL=egl .venv/bin/python scripts/screenshots.py [OUT_DIR] [--only=Why ...]

Each workspace is put in a state a user would look at: Browse filtered to failures, a Scene
with a candidate selected (and one after a live GM2 proposal), Compare side by side with the
filtered-set curves, Replay paused at the failure's moment, Tune after a GA1 run, Record after
a recording, Why after an explanation, and Teach with a tested grasp of the EM's top candidate.
"""

from __future__ import annotations

import socket
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from playwright.sync_api import sync_playwright

from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA, EM_CHECKPOINTS

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
SIZES = ((1440, 900), (1024, 700))
SHOTS = (
    "Browse",
    "Scene",
    "GM2",
    "Why",
    "Compare",
    "Replay",
    "Tune",
    "Teach",
    "Shadow",
    "Library",
    "Record",
)
TAB_OF = {"GM2": "Scene", "Shadow": "Teach", "Library": "Teach"}
"""Shots of a workspace in another state: shot name → the tab it shows."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def failed_grasp(s) -> int:
    c = s.candidates
    order = list(s.top(len(c)))
    return next(i for i in order if c.outcome[i] == "failure" and c.cause[i])


def prepare(s, tab: str) -> None:
    """Put a page's session in the state its workspace's screenshot shows."""
    if tab == "Browse":
        s.panels["browse"].set_filters({"outcome": "failure"})
    elif tab == "Scene":
        s.select_candidate(int(s.top(1)[0]))
    elif tab == "Compare":  # the scene where the EM's top 5 differs most from the GM's
        best, gain = None, -1.0
        for sid in s.panels["browse"].scene_ids:
            s.open_scene(sid)
            ok, sc = s.candidates.success, s.ranking.scores
            d = np.nansum(ok[np.argsort(-sc)[:5]]) - np.nansum(
                ok[np.argsort(-s.candidates.likelihood)[:5]]
            )
            if d > gain:
                best, gain = sid, d
        s.open_scene(best)
        cmp = s.panels["compare"]
        cmp.set_side_by_side(True)
        cmp.compute_set(wait=True).join(timeout=600)
    elif tab == "Replay":
        i = failed_grasp(s)
        s.select_candidate(i)
        rp = s.panels["replay"]
        rp.wait(120)
        if rp.moment is not None:
            rp.jump()
    elif tab == "Tune":
        s.select_candidate(int(s.top(1)[0]))
        s.panels["tune"].run(animate_s=0.0)
    elif tab == "Record":
        s.select_candidate(int(s.top(1)[0]))
        s.panels["record"].record()
    elif tab == "GM2":  # the Scene after a live GM2 proposal, its top candidate selected
        gm = s.panels["gm"]
        gm.gui_gm.value = "GM2"
        gm.propose()
        s.select_candidate(int(s.top(1)[0]))
    elif tab == "Teach":  # a grasp authored on a training object and tested
        s.open_scene("shaker_000-2")
        t = s.panels["teach"]
        t.start()
        c = s.candidates
        ok = [i for i in s.top(len(c)) if c.outcome[i] == "success"]
        t.set_grasp(c.waypoints[int(ok[0])][-1])
        t.gui_status.content = t.test()
    elif tab == "Shadow":  # the Shadow hand picked in Teach, a typed side grasp tested
        s.open_scene("shaker_000-2")
        t = s.panels["teach"]
        t.set_hand("shadow")
        t.set_grasp([0.00107, 0.12189, 0.07292, -0.55169, -0.42242, 0.60884, -0.38277]
                    + [0.0] * 17 + [0.9] + [0.0] * 4)  # fmt: skip
        t.gui_status.content = t.test()
    elif tab == "Library":  # a library object in no store, the shipped power grasp on it
        from ddg.gm._demonstration import Demonstration
        from ddg.gm.demos import demonstration_path

        s.open_scene("shaker_000-2")
        t = s.panels["teach"]
        t.gui_lib.value = "can_000-0"
        t.use_library()
        t.set_grasp(Demonstration.load(demonstration_path("power")).waypoints[-1])
        t.gui_status.content = t.test()
    elif tab == "Why":  # the EM's gradient and occlusion map of its top candidate
        s.select_candidate(int(s.top(1)[0]))
        s.panels["why"].explain()


def main(out: Path, only: set[str] | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="ddg-shots-"))
    app = App(DEMO_DATA, EM_CHECKPOINTS, "browse", port=free_port(), record_dir=tmp)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            for tab in SHOTS:
                if only and tab not in only:
                    continue
                for w, h in SIZES[:1] if tab in ("GM2", "Shadow", "Library") else SIZES:
                    page = browser.new_page(viewport={"width": w, "height": h})
                    page.set_default_timeout(180_000)
                    before = set(app.sessions)
                    app.last_state = None  # each shot starts fresh, not where the last one was
                    page.goto(f"http://127.0.0.1:{app.server.get_port()}")
                    t0 = time.monotonic()
                    while time.monotonic() - t0 < 120:
                        new = [app.sessions[k] for k in set(app.sessions) - before]
                        if new and new[0].bundle is not None and new[0].ranking.scores is not None:
                            break
                        time.sleep(0.2)
                    s = new[0]
                    prepare(s, tab)
                    page.get_by_role("tab", name=TAB_OF.get(tab, tab)).click()
                    time.sleep(4.0)  # the software renderer draws the new layers
                    path = out / f"{tab.lower()}-{w}.png"
                    page.screenshot(path=str(path))
                    print(path, flush=True)
                    page.close()
                    time.sleep(1.0)
            browser.close()
    finally:
        app.stop()


if __name__ == "__main__":
    args = sys.argv[1:]
    names = {a.removeprefix("--only=") for a in args if a.startswith("--only=")}
    dirs = [a for a in args if not a.startswith("--only=")]
    main(Path(dirs[0]) if dirs else Path("docs/screenshots"), names or None)
