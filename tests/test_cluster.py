"""``ddg generate --ray`` on a real two-node Ray cluster on this machine (docs/cluster.md):
a head and a separate worker node, each started by ``ray start``; the worker node's raylet is
killed mid-run, and every planned scene still ends up in the store exactly once.

Teardown kills this test's Ray processes by pid (those whose command line names the cluster's
temp dir, and their children) rather than ``ray stop --force``, which would also stop any other
Ray on a shared machine.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from ddg.data import Dataset

pytestmark = [
    pytest.mark.slow,
    pytest.mark.timeout(300),
    pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc"),
]

SCENES = 3


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _procs() -> dict[int, tuple[int, bytes]]:
    """pid → (parent pid, command line) of every process, from /proc."""
    out = {}
    for d in Path("/proc").glob("[0-9]*"):
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            out[int(d.name)] = (ppid, (d / "cmdline").read_bytes())
        except (OSError, ValueError, IndexError):
            continue
    return out


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cluster_pids(temp_dir: str) -> list[int]:
    """This cluster's processes: command line names its temp dir, or a parent that does."""
    procs = _procs()
    mine = {p for p, (_, cmd) in procs.items() if temp_dir.encode() in cmd and p != os.getpid()}
    grew = True
    while grew:
        kids = {p for p, (pp, _) in procs.items() if pp in mine} - mine
        grew = bool(kids)
        mine |= kids
    return sorted(mine)


def _kill(pids) -> None:
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _ray(env, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    ray_bin = Path(sys.executable).with_name("ray")
    return subprocess.run([str(ray_bin), *args], env=env, capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


def _skip_unless_started(what: str, done: subprocess.CompletedProcess) -> None:
    if done.returncode != 0:
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-3:])
        pytest.skip(f"ray cannot start {what} on this machine: {tail}")


@pytest.fixture
def cluster():
    """(head address, env for every Ray process, the worker node's node-manager port)."""
    pytest.importorskip("ray", reason="ray is not installed (pip install 'ddg[cluster]')")
    if not Path(sys.executable).with_name("ray").is_file():
        pytest.skip(f"no ray command beside {sys.executable}")
    temp_dir = tempfile.mkdtemp(prefix="ddgray-", dir="/tmp")  # short: Ray's socket paths
    token = Path(temp_dir) / "auth_token"
    token.write_text(secrets.token_hex(32))  # Ray's token authentication, on by default
    token.chmod(0o600)
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0"}
    port, worker_nm = _free_port(), _free_port()
    common = ["--num-cpus=1", "--object-store-memory=200000000", "--disable-usage-stats"]
    try:
        _skip_unless_started("a head", _ray(
            env, "start", "--head", f"--port={port}", "--include-dashboard=false",
            f"--temp-dir={temp_dir}", f"--dashboard-port={_free_port()}",
            f"--dashboard-agent-listen-port={_free_port()}", *common))  # fmt: skip
        address = f"127.0.0.1:{port}"
        _skip_unless_started("a second node", _ray(
            env, "start", f"--address={address}", f"--node-manager-port={worker_nm}",
            f"--dashboard-agent-listen-port={_free_port()}", *common))  # fmt: skip
        yield address, env, worker_nm
    finally:
        for _ in range(3):  # processes may still be starting children
            pids = _cluster_pids(temp_dir)
            if not pids:
                break
            _kill(pids)
            time.sleep(0.5)
        shutil.rmtree(temp_dir, ignore_errors=True)


def _worker_raylet(worker_nm: int) -> int:
    flag = f"--node_manager_port={worker_nm}".encode()
    for pid, (_, cmd) in _procs().items():
        if cmd.split(b"\0")[0].endswith(b"raylet") and flag in cmd:
            return pid
    raise AssertionError(f"no raylet with {flag.decode()}")


def _running_scene_task(raylet: int) -> int | None:
    for pid, (ppid, cmd) in _procs().items():
        if ppid == raylet and cmd.startswith(b"ray::_scene_task"):
            return pid
    return None


def test_a_killed_worker_node_loses_and_duplicates_no_scene(cluster, tmp_path):
    address, env, worker_nm = cluster
    root = tmp_path / "store"
    cmd = [sys.executable, "-m", "ddg.cli", "generate", "--out", str(root), "--split", "test",
           "--scenes", str(SCENES), "--per-type", "1", "--n-views", "4", "--no-record",
           "--ray", address, "--json"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        raylet = _worker_raylet(worker_nm)
        deadline = time.monotonic() + 150
        while (task := _running_scene_task(raylet)) is None:
            assert proc.poll() is None, "generation ended before a scene ran on the worker node"
            assert time.monotonic() < deadline, "no scene task started on the worker node"
            time.sleep(0.2)
        time.sleep(1.0)  # into the scene
        os.kill(raylet, signal.SIGKILL)
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err[err.rfind("ddg:") :] if "ddg:" in err else err[-2000:]
    summary = json.loads(out)
    assert summary["failed"] == {}, summary["failed"]
    assert summary["written"] + summary["left_out"] == SCENES, summary
    deadline = time.monotonic() + 10
    while _running(task) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _running(task), "the killed node's scene task is still running"
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["grasp_id", "scene_id"]).to_pylist()
        assert ds.count_scenes() == summary["written"]
    ids = [r["grasp_id"] for r in g]
    assert len(ids) == len(set(ids)), "a grasp was written twice"
    per_scene: dict[str, int] = {}
    for r in g:
        per_scene[r["scene_id"]] = per_scene.get(r["scene_id"], 0) + 1
    assert len(per_scene) == summary["written"]
    # At most one per grasp type (fewer where a type's grasps all touch the table).
    assert all(1 <= n <= 10 for n in per_scene.values()), per_scene
    left_out = {p.name for p in (root / "meta" / "left_out").glob("*")}
    assert not left_out & set(per_scene), "a scene is both written and left out"
