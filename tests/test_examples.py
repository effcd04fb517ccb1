"""Every numbered example in ``examples/`` runs as a user runs it (a fresh interpreter, the
repository root as working directory), with small arguments where the default takes long, so an
API change that breaks an example fails here (issue #19). Each must finish within 60 s on a
2-core machine; the timeout below leaves room for a loaded CI machine."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
       "RERUN_TELEMETRY_ENABLED": "false", "PYTHONUNBUFFERED": "1"}  # fmt: skip
TIMEOUT_S = 180
FAST_GM = ["--per-type", "1", "--n-candidates", "20", "--steps", "5"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(name: str, *args: str) -> str:
    res = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=TIMEOUT_S,
    )  # fmt: skip
    assert res.returncode == 0, f"{name} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout


def test_the_examples_are_numbered_consecutively_and_listed_in_the_readme():
    names = sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert [int(n[:2]) for n in names] == list(range(1, len(names) + 1)), names
    readme = (EXAMPLES / "README.md").read_text()
    for n in names:
        assert n in readme, f"{n} is not in examples/README.md"
        head = (EXAMPLES / n).read_text().split('"""')[1]
        assert head.startswith(n[:2] + " — ") and "Run:" in head, n


def test_01_generate_scene():
    out = run("01_generate_scene.py")
    assert "kept views" in out and re.search(r"view \d+: \d+ points", out)


def test_02_propose_gm1(tmp_path):
    out = run("02_propose_gm1.py", *FAST_GM, "--out", str(tmp_path))
    assert "grasp type" in out and "user_box" in out
    assert len(list(tmp_path.glob("*.npz"))) == 2


def test_03_hand_kinematics(tmp_path):
    out = run("03_hand_kinematics.py", "--out", str(tmp_path / "hand.png"))
    assert "distal link origins" in out and (tmp_path / "hand.png").stat().st_size > 10_000


def test_04_simulate_grasp():
    out = run("04_simulate_grasp.py")
    assert out.count("friction") == 2 and "recorded frames" in out


def test_05_gm_vs_gea():
    out = run("05_gm_vs_gea.py", *FAST_GM)
    assert "V1 (GM1)" in out and "GEA (GM1+EM)" in out


def test_06_tune_grasp():
    out = run("06_tune_grasp.py", *FAST_GM, "--ga-iterations", "1", "--sa-iterations", "0",
              "--sa-perturbations", "1")  # fmt: skip
    assert "GA1" in out and "SA1" in out and "untuned" in out


def test_07_record_scene(tmp_path):
    rrd = tmp_path / "scene.rrd"
    out = run("07_record_scene.py", "--top", "1", "--no-trials", "--out", str(rrd))
    assert rrd.stat().st_size > 0 and f"rerun {rrd}" in out


def test_08_viewer_from_python():
    port = free_port()
    cmd = [sys.executable, str(EXAMPLES / "08_viewer_from_python.py"), "--no-em", "--port",
           str(port), "--serve-seconds", "8"]  # fmt: skip
    p = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, text=True)
    try:
        t0, url = time.monotonic(), None
        while url is None and time.monotonic() - t0 < TIMEOUT_S:
            line = p.stdout.readline()
            if not line and p.poll() is not None:
                break
            if m := re.match(r"serving (http://127\.0\.0\.1:\d+)", line):
                url = m.group(1)
        assert url is not None, "the example never printed its URL"
        with urllib.request.urlopen(url, timeout=30) as r:
            assert r.status == 200
        assert p.wait(timeout=TIMEOUT_S) == 0
    finally:
        if p.poll() is None:
            p.kill()


def test_09_new_hand():
    out = run("09_new_hand.py")
    assert "rejected as expected" in out and "trial on" in out
