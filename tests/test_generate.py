"""Data generation: the paper's steps per scene, resumable, left-out scenes, local and Ray."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ddg.data import Dataset
from ddg.data._generate import GenerateConfig, generate, plan_scenes
from ddg.errors import ConfigError
from ddg.geometry import invert, transform_points
from ddg.gm import GM1, learn_grasp_model
from ddg.gm._synthetic import synthetic_can_demonstration


@pytest.fixture(scope="module")
def can_gm():
    demo, _ = synthetic_can_demonstration(0)
    return GM1([learn_grasp_model(demo)])


@pytest.fixture(scope="module")
def store(tmp_path_factory, can_gm):
    root = tmp_path_factory.mktemp("gen") / "store"
    config = GenerateConfig(split="test", scenes=4, per_type=6, n_views=8)
    summary = generate(root, config, progress=False, gm=can_gm)
    return root, config, summary


def test_plan_is_deterministic_and_cycles_the_split():
    ids = plan_scenes("test", 50)
    assert ids == plan_scenes("test", 50)
    assert ids[0].endswith("-0") and ids[44].endswith("-1")


def test_every_planned_scene_is_written_or_left_out(store):
    root, config, s = store
    assert s["planned"] == config.scenes
    assert s["written"] + s["left_out"] == config.scenes
    with Dataset.open(root) as ds:
        assert ds.count_scenes() == s["written"]
        scenes_with_grasps = set(ds.grasps(columns=["scene_id"]).column("scene_id").to_pylist())
        assert len(scenes_with_grasps) == s["written"]


def test_written_scenes_have_a_success_and_grasps_ranked(store):
    root, _, s = store
    if s["written"] == 0:
        pytest.skip("the synthetic can model found no success on these scenes")
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["scene_id", "gm_rank", "outcome", "view_id"]).to_pylist()
    by_scene = {}
    for r in g:
        by_scene.setdefault(r["scene_id"], []).append(r)
    for rows in by_scene.values():
        assert any(r["outcome"] == "success" for r in rows)
        assert sorted(r["gm_rank"] for r in rows) == list(range(len(rows)))
        # Grasps are paired with the further views, not the generating view I0.
        assert all(r["view_id"] != 0 for r in rows)


def test_camera_frame_trajectory_matches_its_view(store):
    root, _, s = store
    if s["written"] == 0:
        pytest.skip("no scene written")
    with Dataset.open(root) as ds:
        gid = ds.grasps(where="outcome = 'success'", columns=["grasp_id"], limit=1)
        a = ds.grasp_arrays(gid.column("grasp_id")[0].as_py())
    p_cam = transform_points(invert(a["view"].T_world_cam), a["traj_world"][:, :3].astype(float))
    np.testing.assert_allclose(p_cam, a["traj_cam"][:, :3], atol=1e-5)
    assert a["recording"] is not None


def test_rerun_resumes_without_duplicates(store, can_gm):
    root, config, s = store
    again = generate(root, config, progress=False, gm=can_gm)
    assert again["already_done"] == config.scenes and again["written"] == 0
    with Dataset.open(root) as ds:
        ids = ds.grasps(columns=["grasp_id"]).column("grasp_id").to_pylist()
    assert len(ids) == len(set(ids))


def test_bad_config_is_an_error():
    with pytest.raises(ConfigError, match="split"):
        GenerateConfig(split="holdout")
    with pytest.raises(ConfigError, match="known: gm1, gm2"):
        GenerateConfig(gm="gm3")
    assert GenerateConfig(gm="gm2").kept_per_type == 50  # the paper's DS2
    assert GenerateConfig().kept_per_type == 10


def test_a_gm2_store_leaves_out_the_grasps_that_hit_the_table(tmp_path, can_gm, monkeypatch):
    """The paper's DS2 rule: table-colliding grasps are removed (here every third trial is made
    to collide with the table, so the rule is seen to act)."""
    import dataclasses

    import ddg.sim

    real, calls = ddg.sim.simulate, []

    def simulate(*args, **kwargs):
        calls.append(1)
        r = real(*args, **kwargs)
        if len(calls) % 3 == 0:
            return dataclasses.replace(r, outcome="collided", cause="collided_table")
        return r

    monkeypatch.setattr(ddg.sim, "simulate", simulate)
    config = GenerateConfig(split="test", scenes=1, gm="gm2", per_type=6, n_views=4)
    summary = generate(tmp_path / "s", config, progress=False, gm=can_gm)
    assert summary["removed_table"] == len(calls) // 3 > 0
    assert summary["grasps"] == len(calls) - summary["removed_table"]
    assert "collided_table" not in summary["outcomes"]
    if summary["written"]:
        with Dataset.open(tmp_path / "s") as ds:
            g = ds.grasps(columns=["outcome", "gm_rank"]).to_pylist()
        assert len(g) == summary["grasps"]
        assert "collided" not in {r["outcome"] for r in g}
        assert sorted(r["gm_rank"] for r in g) == list(range(len(g)))  # ranks of the kept


def _committed_scenes(root) -> int:
    d = root / "index" / "scenes"
    return len(list(d.glob("*.parquet"))) if d.is_dir() else 0


def test_kill_9_then_the_same_command_completes_the_set(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    root = tmp_path / "store"
    cmd = [sys.executable, "-m", "ddg.cli", "generate", "--out", str(root), "--split", "test",
           "--scenes", "3", "--per-type", "1", "--n-views", "6", "--json"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 240
    while _committed_scenes(root) + len(list((root / "meta").glob("left_out/*"))) < 1:
        assert proc.poll() is None, "generation ended before it could be killed"
        assert time.monotonic() < deadline, "no scene committed in time"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stderr
    import json

    summary = json.loads(done.stdout)
    assert summary["already_done"] >= 1
    assert summary["already_done"] + summary["written"] + summary["left_out"] == 3
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["grasp_id", "scene_id"]).to_pylist()
        n_scenes = ds.count_scenes()
    ids = [r["grasp_id"] for r in g]
    assert len(ids) == len(set(ids)), "a grasp was written twice"
    per_scene = {}
    for r in g:
        per_scene[r["scene_id"]] = per_scene.get(r["scene_id"], 0) + 1
    assert len(per_scene) == n_scenes
    assert all(n == 10 for n in per_scene.values()), per_scene  # one per grasp type, none lost


def test_ray_runs_the_same_scene_tasks(tmp_path):
    pytest.importorskip("ray")
    config = GenerateConfig(split="test", scenes=1, per_type=1, n_views=4)
    summary = generate(tmp_path / "ray", config, ray_address="local", progress=False)
    local = generate(tmp_path / "local", config, progress=False)
    assert summary["grasps"] == local["grasps"] == 10
    assert summary["outcomes"] == local["outcomes"]


def test_a_view_too_sparse_for_the_gm_leaves_the_scene_out(tmp_path):
    from ddg.errors import SensingError

    class SparseGM:
        def propose(self, *args, **kwargs):
            raise SensingError("cloud of 405 points gave 37 valid surface features")

    config = GenerateConfig(split="test", scenes=2, per_type=1, n_views=3)
    s = generate(tmp_path / "s", config, progress=False, gm=SparseGM())
    assert s["left_out"] == 2 and s["written"] == 0
    assert sorted(p.name for p in (tmp_path / "s" / "meta" / "left_out").iterdir()) == sorted(
        plan_scenes("test", 2)
    )


_DIED = "NodeDiedError after 3 retries: the node died"


def _one_failure_then_no_proposals(calls):
    """A ``_generate._results`` stand-in: the first scene of the first run fails for good (as a
    Ray task does after its retries), every other scene comes back without proposals."""
    from ddg.data._generate import SceneData, SceneFailure

    def results(todo, config, workers, ray_address, gm=None):
        calls.append(list(todo))
        for s in todo:
            if len(calls) == 1 and s == todo[0]:
                yield s, SceneFailure(_DIED)
            else:
                yield s, SceneData(None, [], [], [], np.zeros((0, 10, 0)), None, None)

    return results


def test_a_failed_scene_is_reported_and_the_rerun_retries_it(tmp_path, monkeypatch):
    from ddg.data import _generate

    calls: list[list[str]] = []
    monkeypatch.setattr(_generate, "_results", _one_failure_then_no_proposals(calls))
    config = GenerateConfig(split="test", scenes=3)
    ids = plan_scenes("test", 3)
    first = generate(tmp_path / "s", config, progress=False)
    assert first["failed"] == {ids[0]: _DIED}
    assert first["left_out"] == 2 and first["written"] == 0
    assert not (tmp_path / "s" / "meta" / "left_out" / ids[0]).exists()  # not marked as done
    again = generate(tmp_path / "s", config, progress=False)
    assert calls[1] == [ids[0]], "the re-run should redo the failed scene alone"
    assert again["failed"] == {} and again["already_done"] == 2 and again["left_out"] == 1


def test_the_cli_exits_1_naming_each_failed_scene(tmp_path, monkeypatch, capsys):
    import json

    from ddg.cli import main
    from ddg.data import _generate

    monkeypatch.setattr(_generate, "_results", _one_failure_then_no_proposals([]))
    status = main(["generate", "--out", str(tmp_path / "s"), "--split", "test", "--scenes", "2",
                   "--json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert status == 1
    first = plan_scenes("test", 1)[0]
    assert json.loads(out)["failed"] == {first: _DIED}
    assert f"1 scenes failed for good (not written):\n  {first}: {_DIED}\n" in err
    assert "re-run the same command to retry them" in err


def test_zero_workers_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="workers must be >= 1; got 0"):
        generate(tmp_path / "s", GenerateConfig(split="test", scenes=1), workers=0)
    assert not (tmp_path / "s").exists()


# -- the worker pool: a bounded window, Ctrl-C, a killed parent ---------------------------------


def _fake_worker(args):
    """A stand-in for ``_generate._worker`` that spawned workers import from this module: a
    0.2 s "scene" with one success and a 1 MB array."""
    import time
    from types import SimpleNamespace

    from ddg.data._generate import SceneData

    scene_id, _ = args
    time.sleep(0.2)
    success = SimpleNamespace(outcome="success", cause=None)
    return scene_id, SceneData(None, [], [], [success], np.ones((1, 10, 12_800)), None, None)


def test_the_pool_keeps_a_bounded_window_and_drops_written_scenes(tmp_path, monkeypatch):
    import weakref
    from concurrent.futures import ProcessPoolExecutor

    from ddg.data import _generate
    from ddg.data._writer import DatasetWriter

    monkeypatch.setattr(_generate, "_worker", _fake_worker)
    submitted = []
    submit = ProcessPoolExecutor.submit

    def counting_submit(self, fn, *args, **kwargs):
        submitted.append(args[0][0])
        return submit(self, fn, *args, **kwargs)

    refs, alive, in_flight = [], [], []

    def write_scene(self, scene, views, depth, grasps, trajectories, *args, **kwargs):
        refs.append(weakref.ref(trajectories))
        alive.append(sum(r() is not None for r in refs[:-1]))  # earlier scenes still in memory
        in_flight.append(len(submitted) - len(refs) + 1)  # submitted, not written, this one too

    monkeypatch.setattr(ProcessPoolExecutor, "submit", counting_submit)
    monkeypatch.setattr(DatasetWriter, "write_scene", write_scene)
    workers, n = 2, 16
    s = generate(tmp_path / "s", GenerateConfig(split="test", scenes=n), workers=workers,
                 progress=False)  # fmt: skip
    assert s["written"] == n and len(refs) == n and sorted(submitted) == plan_scenes("test", n)
    # Submitting everything at once kept every result alive in its future (15.8 GB at 612).
    assert max(alive) <= 1, alive
    assert max(in_flight) <= _generate.WINDOW_PER_WORKER * workers, in_flight


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc; psutil is not a dependency)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _pool_workers(pid: int) -> list[int]:
    """The spawned worker processes of ``pid`` (not its resource tracker)."""
    out = []
    for c in _children(pid):
        try:
            cmdline = Path(f"/proc/{c}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            out.append(c)
    return out


def _generate_cmd(root, scenes: int) -> list[str]:
    import sys

    return [sys.executable, "-m", "ddg.cli", "generate", "--out", str(root), "--split", "test",
            "--scenes", str(scenes), "--per-type", "1", "--n-views", "4", "--no-record",
            "--workers", "2", "--json"]  # fmt: skip


def _wait_for(what: str, cond, proc, timeout_s: float) -> None:
    import time

    deadline = time.monotonic() + timeout_s
    while not cond():
        assert proc.poll() is None, f"generation ended before {what}"
        assert time.monotonic() < deadline, f"no {what} within {timeout_s:g} s"
        time.sleep(0.1)


def _kill_what_is_left(proc, workers: list[int]) -> None:
    """A test's cleanup: the command's process group and any worker still running."""
    import os
    import signal

    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    for w in workers:
        if _running(w):
            os.kill(w, signal.SIGKILL)


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc")


@needs_proc
@pytest.mark.slow
def test_ctrl_c_stops_generation_at_once_and_the_rerun_resumes(tmp_path):
    import json
    import os
    import signal
    import subprocess
    import time

    root = tmp_path / "store"
    cmd = _generate_cmd(root, scenes=8)  # > the 4 in flight: some can never start
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}  # a SIGABRT dumps every thread's stack

    def default_sigint() -> None:
        # As from a terminal. A child inherits an ignored SIGINT, and Python then never raises
        # KeyboardInterrupt: when an earlier test in this pytest process had left SIGINT
        # ignored, the command ran every scene to the end (27.7 s in a fresh-clone run).
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=env, preexec_fn=default_sigint)  # fmt: skip
    workers: list[int] = []
    try:
        _wait_for("scene committed", lambda: _committed_scenes(root) >= 1, proc, 300)
        workers = _pool_workers(proc.pid)
        assert workers, "no worker processes to stop"
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # say where it hangs (one fresh-clone run: > 30 s)
            os.kill(proc.pid, signal.SIGABRT)
            _, err = proc.communicate(timeout=30)
            pytest.fail(f"no exit 60 s after Ctrl-C; the parent's threads:\n{err[-8000:]}")
        stop_s = time.monotonic() - t0
    finally:
        _kill_what_is_left(proc, workers)
    # Before: the parent waited for every queued scene (shutdown(wait=True)) and wrote them all
    # (17.8 s). Now nothing queued runs: the stop takes 0.5 s on a quiet machine, and 6.7 s and
    # 11.9 s were seen in fresh-clone runs with the whole suite loading both cores, so the
    # time is only bounded loosely; that the queued scene was never written is the test.
    left_out = root / "meta" / "left_out"
    finished = _committed_scenes(root) + (len(list(left_out.iterdir())) if left_out.is_dir() else 0)
    assert finished < 8, f"every scene ran to the end ({stop_s:.1f} s)"
    assert stop_s < 60.0, f"took {stop_s:.1f} s to stop"
    assert proc.returncode == 130, err
    assert "interrupted" in err and "re-run the same command to resume" in err, err
    assert not [w for w in workers if _running(w)], "workers outlived the interrupted parent"
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["already_done"] >= 1
    assert summary["already_done"] + summary["written"] + summary["left_out"] == 8
    with Dataset.open(root) as ds:
        g = ds.grasps(columns=["grasp_id", "scene_id"]).to_pylist()
        n_scenes = ds.count_scenes()
    ids = [r["grasp_id"] for r in g]
    assert len(ids) == len(set(ids)), "a grasp was written twice"
    assert len({r["scene_id"] for r in g}) == n_scenes


@needs_proc
@pytest.mark.slow
def test_workers_exit_when_the_parent_is_killed(tmp_path):
    import os
    import signal
    import subprocess
    import time

    root = tmp_path / "store"
    proc = subprocess.Popen(_generate_cmd(root, scenes=4),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    workers: list[int] = []
    try:
        # Mid-run, as in the report: the workers' check of their parent starts once they
        # have imported ddg, a few seconds after they are spawned.
        _wait_for("scene committed", lambda: _committed_scenes(root) >= 1, proc, 300)
        workers = _pool_workers(proc.pid)
        assert len(workers) == 2, workers
        os.kill(proc.pid, signal.SIGKILL)  # the parent only: its workers are not signalled
        proc.wait()
        deadline = time.monotonic() + 3.0
        while any(_running(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        orphans = [w for w in workers if _running(w)]
    finally:
        for w in workers:
            if _running(w):
                os.kill(w, signal.SIGKILL)
    assert not orphans, f"worker processes {orphans} outlived their killed parent by 3 s"


@needs_proc
@pytest.mark.slow
def test_a_worker_killed_by_the_os_is_one_clear_error_and_the_store_stays_whole(tmp_path):
    import os
    import signal
    import subprocess

    root = tmp_path / "store"
    proc = subprocess.Popen(_generate_cmd(root, scenes=8), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    workers: list[int] = []
    try:
        _wait_for("scene committed", lambda: _committed_scenes(root) >= 1, proc, 300)
        workers = _pool_workers(proc.pid)
        assert workers, "no worker processes"
        os.kill(workers[0], signal.SIGKILL)  # what the OS's out-of-memory killer does
        _, err = proc.communicate(timeout=120)
    finally:
        _kill_what_is_left(proc, workers)
    assert proc.returncode == 2, err
    assert "worker process died" in err and "re-run the same command to resume" in err, err
    assert "Traceback" not in err, err
    assert not [w for w in workers if _running(w)], "workers outlived the failed run"
    with Dataset.open(root) as ds:
        ids = [r["grasp_id"] for r in ds.grasps(columns=["grasp_id"]).to_pylist()]
        assert ds.count_scenes() >= 1
    assert len(ids) == len(set(ids)), "a grasp was written twice"


def _send_half_a_result() -> None:
    """Pool task: write the start of a result message on the worker's result pipe and stall, as
    a worker does when it is stopped halfway through sending a scene."""
    import os
    import struct
    import sys
    import time

    frame = sys._getframe()
    while frame.f_code.co_name != "_process_worker":
        frame = frame.f_back
    writer = frame.f_locals["result_queue"]._writer
    os.write(writer.fileno(), struct.pack("!i", 1 << 20) + b"only the start")
    time.sleep(120)


def test_stopping_the_pool_mid_result_does_not_leave_a_thread_that_blocks_exit():
    import multiprocessing as mp
    import time
    from concurrent.futures import ProcessPoolExecutor

    from ddg._pool import stop_pool

    ex = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"))
    pending = {ex.submit(_send_half_a_result)}
    thread, queue = ex._executor_manager_thread, ex._result_queue
    time.sleep(8.0)  # the worker starts (spawn: ~2 s) and the manager reads the message's start
    stop_pool(ex, pending)
    thread.join(timeout=10.0)
    stuck = thread.is_alive()
    if stuck:  # let this process exit all the same
        queue._writer.close()
    assert not stuck, "the executor's manager thread still waits for the rest of a result"
