"""Screenshots of `ddg record` recordings as rerun's web viewer opens them, into docs/:
``rerun_recording.png``, a whole-scene recording of can_017-0 ranked by the shipped evaluator,
with GM1's ranking beside it and a GA1 run, in the shipped layout; ``rerun_all_views.png``, the
best three grasps with every view of the layout in one grid, as
``tests/test_record_browser.py`` checks them; ``rerun_why.png``, ``ddg record --why``: the
EM's gradient arrows at the wrist, per-joint bars and occlusion map of its top grasp. Headless
Debian chromium through playwright; rerun renders in software here, so each page is given time
to load.

    MUJOCO_GL=egl RERUN_TELEMETRY_ENABLED=false .venv/bin/python scripts/rrd_screenshots.py [OUT]
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from ddg.data import Dataset
from ddg.em import shipped_checkpoint
from ddg.record import drop_empty_views, grid_layout, load_layout, record_scene
from ddg_viz._defaults import DEMO_DATA

LOAD_S = 90.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def shoot(rrd: Path, png: Path) -> None:
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
    web, grpc = free_port(), free_port()
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}
    server = subprocess.Popen(
        [rerun, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port",
         str(grpc), str(rrd)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        time.sleep(3)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path="/usr/bin/chromium",
                                  args=["--headless", "--no-sandbox", "--disable-gpu"])  # fmt: skip
            page = b.new_page(viewport={"width": 1440, "height": 900})
            page.goto(f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}"
                      "%2Fproxy&renderer=webgl")  # fmt: skip
            time.sleep(LOAD_S)
            page.screenshot(path=str(png), timeout=120_000)
            b.close()
    finally:  # the rerun command's child is the web server: end the whole group
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    print("wrote", png)


def main(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, Dataset.open(DEMO_DATA) as ds:
        whole = Path(tmp) / "whole.rrd"
        s = record_scene(whole, ds, "can_017-0", em=shipped_checkpoint(), tune=("GA1",))
        print(
            f"can_017-0: {s.bytes / 1e6:.1f} MB, {s.n_candidates} candidates, {s.n_trials} trials"
        )
        shoot(whole, out / "rerun_recording.png")
        lay = grid_layout(drop_empty_views(load_layout(), tuning=False, trials=True))
        grid = Path(tmp) / "grid.rrd"
        record_scene(grid, ds, "can_017-0", grasps="top:3", layout=lay)
        shoot(grid, out / "rerun_all_views.png")
        shoot_why(ds, Path(tmp) / "why.rrd", out / "rerun_why.png")


def shoot_why(ds, rrd: Path, png: Path) -> None:
    lay = grid_layout(drop_empty_views(load_layout(), tuning=False, trials=False, why=True))
    record_scene(rrd, ds, "can_017-0", grasps="top:3", layout=lay, trials=False,
                 em=shipped_checkpoint(), why=True)  # fmt: skip
    shoot(rrd, png)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs"))
