"""A written .rrd opened in rerun's own web viewer (``rerun --serve-web``) in headless chromium:
at first open, without touching the timeline menu, every view of the shipped blueprint shows
its data, and the object fills at least a fifth of the 3-D views' height (issue #18).

The recording is a bundled demo scene's best three grasps with their trials. Its blueprint is
the shipped layout's views laid out as one grid with the side panels folded, so that a single
screenshot shows every view at a known place (rerun draws its whole UI on one canvas: a tab
cannot be clicked by name). The 3-D views are found by the object's colour; the bars by the
trial outcome's colour; the depth image and the event table by their pixel spread.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
RERUN = shutil.which("rerun", path=str(Path(sys.executable).parent))
pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian chromium at /usr/bin/chromium"),
    pytest.mark.skipif(RERUN is None, reason="the rerun CLI is not installed"),
]
W, H = 1440, 900
TOP, BOTTOM = 36, 760  # rerun's top bar and time panel at this window size, px
OBJECT_RGB = (120, 160, 220)
SUCCESS_RGB = (46, 160, 67)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def near(img: np.ndarray, rgb, tol: float = 60.0) -> np.ndarray:
    """Pixels within ``tol`` of a colour, shading allowed: same hue direction, any brightness."""
    c = np.asarray(rgb, np.float64)
    px = img.astype(np.float64)
    scale = (px @ c) / (c @ c)  # the brightness that best matches
    return (np.linalg.norm(px - scale[..., None] * c, axis=-1) < tol * 0.5) & (scale > 0.4)


def cells(img: np.ndarray, n: int, cols: int = 3) -> list[np.ndarray]:
    """The n grid cells of the viewport, row-major, without their title bars."""
    rows = -(-n // cols)
    h, w = (BOTTOM - TOP) / rows, W / cols
    out = []
    for k in range(n):
        r, c = divmod(k, cols)
        y0, x0 = int(TOP + r * h + 30), int(c * w + 6)
        out.append(img[y0 : int(TOP + (r + 1) * h - 6), x0 : int((c + 1) * w - 6)])
    return out


@pytest.fixture(scope="module")
def grid_rrd(tmp_path_factory):
    from test_viz_session import demo_data_or_skip

    from ddg.data import Dataset
    from ddg.record import drop_empty_views, grid_layout, load_layout, record_scene

    demo = demo_data_or_skip()
    lay = grid_layout(drop_empty_views(load_layout(), tuning=False, trials=True))
    names = list(lay["view"])
    out = tmp_path_factory.mktemp("rrd") / "grid.rrd"
    with Dataset.open(demo) as ds:
        record_scene(out, ds, "can_017-0", grasps="top:3", layout=lay)
    return out, names, lay


def test_every_view_shows_its_data_at_first_open(grid_rrd):
    sync_api = pytest.importorskip("playwright.sync_api")
    from PIL import Image

    out, names, lay = grid_rrd
    web, grpc = free_port(), free_port()
    env = {**os.environ, "RERUN_TELEMETRY_ENABLED": "false"}
    server = subprocess.Popen(
        [RERUN, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port",
         str(grpc), str(out)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    url = (f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
           "&renderer=webgl")  # fmt: skip
    failures: dict[str, str] = {}
    try:
        with sync_api.sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--headless",
                                  "--no-sandbox", "--disable-gpu"])  # fmt: skip
            page = b.new_page(viewport={"width": W, "height": H})
            t0 = time.monotonic()
            while True:
                try:
                    page.goto(url, timeout=30_000)
                    break
                except sync_api.Error:  # the web server is still starting
                    if time.monotonic() - t0 > 60:
                        raise
                    time.sleep(1)
            deadline = time.monotonic() + 240  # a shared 2-core machine renders in software
            img = None
            while time.monotonic() < deadline:
                time.sleep(5)
                png = page.screenshot(timeout=120_000)
                img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
                failures = _check(img, names, lay)
                if not failures:
                    break
            if failures and img is not None:
                art = Path(__file__).resolve().parent.parent / "test-artifacts"
                art.mkdir(exist_ok=True)
                Image.fromarray(img).save(art / "rrd-first-open.png")
            b.close()
    finally:
        # The rerun command is a wrapper that starts the viewer binary as its child: end the
        # whole group, or the web server lives on (two left by earlier runs ate a core each).
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    assert not failures, failures


def _check(img: np.ndarray, names: list[str], lay: dict) -> dict[str, str]:
    """View name → what is missing, for each view that does not show its data yet."""
    bad = {}
    for name, cell in zip(names, cells(img, len(names)), strict=True):
        kind = lay["view"][name]["type"]
        if kind == "3d":
            obj = near(cell, OBJECT_RGB)
            rows = np.flatnonzero(obj.mean(axis=1) > 0.01)
            height = (rows[-1] - rows[0]) / len(cell) if len(rows) else 0.0
            if height < 0.2:
                bad[name] = f"the object spans {height:.0%} of the view's height (want >= 20%)"
            if name == "trial" and near(cell, SUCCESS_RGB).mean() < 0.01:
                bad[name] = "no hand in the trial's outcome colour"
        elif kind == "barchart":  # rerun fills bars lighter than their colour: test the hue
            px = cell.astype(np.int64)
            green = px[..., 1] - np.maximum(px[..., 0], px[..., 2]) > 40
            if green.mean() < 0.05:
                bad[name] = f"no bars in the success colour ({green.mean():.1%} of the view)"
        elif cell.std() < 20:
            bad[name] = f"blank (pixel spread {cell.std():.1f})"
    return bad
