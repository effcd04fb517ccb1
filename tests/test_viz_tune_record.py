"""Tune and Record workspaces: progress and cancellation of ``ddg.opt``, magnified iterates,
checked parameters, what a recording of the page holds, and names that never overwrite."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")
os.environ.setdefault("MUJOCO_GL", "egl")

from rerun.chunk import RrdReader  # noqa: E402
from test_opt import HI, LO, _start, toy_objective  # noqa: E402
from test_viz_session import (  # noqa: E402
    demo_data_or_skip,
    free_port,
    save_lite_checkpoint,
)

from ddg.errors import ConfigError  # noqa: E402
from ddg.geometry import quat_angle, quat_multiply  # noqa: E402
from ddg.opt import (  # noqa: E402
    GAConfig,
    SAConfig,
    displacement,
    gradient_ascent,
    magnify,
    simulated_annealing,
    suggest_magnification,
)
from ddg.record import rrd_file_name, unused_path  # noqa: E402
from ddg_viz import App  # noqa: E402
from ddg_viz._defaults import DEMO_DATA  # noqa: E402
from ddg_viz.panels.tune import GHOST_OPACITY  # noqa: E402

torch.set_num_threads(1)
NO_WALL = lambda w: False  # noqa: E731 - SA without a table


# -- ddg.opt: progress, cancellation, magnification -----------------------------------------


def test_ga_reports_every_iterate_and_hooks_leave_the_result_unchanged():
    seen = []
    cfg = GAConfig(method="ga3", iterations=12)
    hooked = gradient_ascent(toy_objective, _start(), 1, (LO, HI), cfg, progress=seen.append,
                             cancel=lambda: False)  # fmt: skip
    plain = gradient_ascent(toy_objective, _start(), 1, (LO, HI), cfg)
    assert np.array_equal(hooked.path, plain.path) and np.array_equal(hooked.scores, plain.scores)
    assert [p.iteration for p in seen] == list(range(13)) and {p.total for p in seen} == {12}
    np.testing.assert_allclose([p.score for p in seen], plain.scores)
    np.testing.assert_array_equal(seen[-1].waypoints, plain.waypoints)
    assert not hooked.cancelled


def test_sa_reports_every_iteration_and_hooks_leave_the_seeded_result_unchanged():
    seen = []
    cfg = SAConfig(method="sa3", iterations=5, patience=5, sigma_position=0.01)
    hooked = simulated_annealing(toy_objective, _start(), 0, (LO, HI), NO_WALL, cfg, rng=3,
                                 progress=seen.append, cancel=lambda: False)  # fmt: skip
    plain = simulated_annealing(toy_objective, _start(), 0, (LO, HI), NO_WALL, cfg, rng=3)
    assert np.array_equal(hooked.path, plain.path) and hooked.score == plain.score
    assert [p.iteration for p in seen] == list(range(plain.n_iterations + 1))
    np.testing.assert_allclose([p.score for p in seen], plain.scores)


@pytest.mark.parametrize("tuner", ["ga", "sa"])
def test_a_cancelled_run_stops_within_one_iteration_with_the_iterates_so_far(tuner):
    seen = []
    stop_at = 3

    def run(**hooks):
        if tuner == "ga":
            return gradient_ascent(toy_objective, _start(), 0, (LO, HI), GAConfig(iterations=40),
                                   **hooks)  # fmt: skip
        cfg = SAConfig(iterations=40, patience=40, sigma_position=0.01)
        return simulated_annealing(toy_objective, _start(), 0, (LO, HI), NO_WALL, cfg, rng=1,
                                   **hooks)  # fmt: skip

    full = run()
    part = run(progress=seen.append, cancel=lambda: bool(seen) and seen[-1].iteration >= stop_at)
    assert part.cancelled and not full.cancelled
    assert part.n_iterations == stop_at and len(part.scores) == stop_at + 1
    assert len(part.accepted) == stop_at
    np.testing.assert_array_equal(part.path, full.path[: stop_at + 1])
    np.testing.assert_allclose(part.scores, full.scores[: stop_at + 1])
    if tuner == "ga":
        np.testing.assert_array_equal(part.waypoints, full.path[stop_at])


def test_magnify_scales_positions_joints_and_the_wrist_rotation():
    start = _start()
    it = start.copy()
    it[:, :3] += [0.0002, -0.0001, 0.0003]  # 0.37 mm
    it[:, 7:] += 0.001
    half = np.radians(0.05) / 2  # 0.1° about z
    it[:, 3:7] = quat_multiply(np.array([np.cos(half), 0, 0, np.sin(half)]), start[:, 3:7])
    path = np.stack([start, it])
    big = magnify(start, path, 50)
    np.testing.assert_allclose(big[0], start, atol=1e-12)
    np.testing.assert_allclose(big[1, :, :3], start[:, :3] + 50 * (it[:, :3] - start[:, :3]))
    np.testing.assert_allclose(big[1, :, 7:], start[:, 7:] + 50 * 0.001)
    np.testing.assert_allclose(quat_angle(start[:, 3:7], big[1, :, 3:7]), 50 * 2 * half)
    np.testing.assert_allclose(magnify(start, it, 1), it, atol=1e-12)
    clamped = magnify(start, it, 200, LO, np.full(20, 0.7))
    assert clamped[..., 7:].max() <= 0.7
    moved = displacement(start, path)
    assert moved.position_mm[0] == 0 and moved.position_mm[1] == pytest.approx(0.3742, abs=1e-4)
    assert moved.rotation_deg[1] == pytest.approx(0.05, rel=1e-4)
    assert moved.joint_deg[1] == pytest.approx(np.degrees(0.001))
    assert suggest_magnification(moved) == 200  # 0.37 mm x 50 < 25 mm <= x 200
    assert suggest_magnification(moved, visible=10.0) == 50
    with pytest.raises(ConfigError, match="magnification"):
        magnify(start, it, 0.5)


# -- ddg.record: names -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, match",
    [
        ("../../escape.rrd", "folder"),
        ("sub/scene.rrd", "folder"),
        ("C:\\x.rrd", "folder"),
        (".hidden.rrd", "dot"),
        ("scene.txt", "end in .rrd"),
        ("", "no file name"),
        ("a*b.rrd", "character"),
    ],
)
def test_a_file_name_from_the_page_must_be_a_bare_rrd_name(text, match):
    with pytest.raises(ConfigError, match=match):
        rrd_file_name(text)


def test_unused_path_never_returns_an_existing_file(tmp_path):
    a = unused_path(tmp_path / "out", "scene-x.rrd")
    b = unused_path(tmp_path / "out", "scene-x.rrd")
    c = unused_path(tmp_path / "out", "scene-x.rrd")
    assert [p.name for p in (a, b, c)] == ["scene-x.rrd", "scene-x-2.rrd", "scene-x-3.rrd"]
    assert all(p.is_file() for p in (a, b, c))


# -- the viewer ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from ddg_viz._demo_store import build_demo_store

    root = tmp_path_factory.mktemp("tr") / "store"
    build_demo_store(root, n_scenes=1, n_grasps=8, n_views=2)
    em = tmp_path_factory.mktemp("tr-em")
    save_lite_checkpoint(em)
    a = App(root, em, "browse", port=free_port())
    yield a
    a.stop()


def _tuning_session(app):
    s = app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    return s, s.panels["tune"]


@pytest.mark.parametrize(
    "family, field, value, match",
    [
        ("ga", "iterations", "1e9", "GA iterations: '1e9' is out of range"),
        ("ga", "iterations", "2.5", "not a whole number"),
        ("ga", "lr_position", "abc", "not a number"),
        ("ga", "lr_joint", "-0.1", "out of range"),
        ("sa", "temperature", "0", "SA temperature"),
        ("sa", "perturbations", "0", "SA perturbations"),
        ("seed", None, "1.5", "SA seed: '1.5' is not a whole number"),
        ("seed", None, "-3", "SA seed"),
    ],
)
def test_a_bad_parameter_is_one_notification_and_nothing_runs(app, family, field, value, match):
    s, tune = _tuning_session(app)
    handle = tune.gui_seed if family == "seed" else getattr(tune, f"gui_{family}")[field]
    handle.value = value
    before = len(s.notices)
    assert s.guard("Tune", tune.run, 0.0) is None
    assert len(s.notices) == before + 1 and s.notices[-1].error
    assert match in s.notices[-1].body
    assert tune.result is None and tune.progress == [] and not any("tune" in e for e in s.events)


def test_the_iterate_is_drawn_magnified_over_the_ghost_of_the_original(app):
    from ddg.hands import fk

    s, tune = _tuning_session(app)
    tune.gui_ga["iterations"].value = "20"
    res = tune.run(animate_s=0.0)
    p0, pk = tune.path_world[0], tune.path_world[-1]
    assert tune.factor == suggest_magnification(displacement(p0, tune.path_world))
    tune.gui_magnify.value = "10"  # the dropdown redraws
    assert tune.factor == 10
    np.testing.assert_allclose(tune.drawn_world[-1][:, :3], p0[:, :3] + 10 * (pk - p0)[:, :3])
    tune.show_iterate(res.n_iterations)
    T = fk(tune.rig.hand, tune.drawn_world[-1][-1])
    np.testing.assert_allclose(tune.rig.gui_frames[0].position, T[0, :3, 3], atol=1e-6)
    assert tune.ghost is not None and tune.ghost.opacity == pytest.approx(GHOST_OPACITY)
    assert "magnified" in tune.label.text and "×10" in tune.gui_readout.content
    mm = 1000 * np.linalg.norm(pk[-1, :3] - p0[-1, :3])
    assert f"{mm:.3f} mm" in tune.gui_readout.content  # the true move, not the drawn one
    assert [k for k, _ in tune.progress] == list(range(21))
    assert "iteration 20 / 20" in tune.gui_status.content


def test_cancel_keeps_the_partial_result_and_says_so(app):
    s, tune = _tuning_session(app)
    report = tune._on_progress

    def cancel_at_7(p):
        report(p)
        if p.iteration == 7:
            tune.cancel()

    tune._on_progress = cancel_at_7
    res = tune.run(animate_s=0.0)
    assert res.cancelled and res.n_iterations == 7 and len(tune.path_world) == 8
    assert "cancelled" in tune.gui_status.content and "7 / 50" in tune.gui_status.content
    assert "cancelled" in tune.gui_result.content and "tune GA1 cancelled" in s.events
    del tune._on_progress
    assert not tune.run(animate_s=0.0).cancelled  # the next run starts afresh


def _rows(path):
    r = RrdReader(path)
    (store,) = r.recordings()
    paths, rows, cols = set(), {}, {}
    for c in r.stream(store=store):
        paths.add(c.entity_path)
        cols.setdefault(c.entity_path, set()).update(c.to_record_batch().schema.names)
        if not c.is_static:
            for t in c.timeline_names:
                rows[(c.entity_path, t)] = rows.get((c.entity_path, t), 0) + c.num_rows
    return paths, rows, cols


def test_record_writes_what_the_page_shows_without_overwriting(app, tmp_path, monkeypatch):
    monkeypatch.setattr(app, "record_dir", tmp_path / "rec", raising=False)
    s, tune = _tuning_session(app)
    tune.gui_ga["iterations"].value = "6"
    tune.run(animate_s=0.0)
    i = next(k for k in range(len(s.candidates)) if s.candidates.outcome[k] != "collided")
    s.select_candidate(i)  # the Replay tab loads its stored trial
    got = []
    s.api.send_file_download = lambda name, data: got.append((name, len(data)))
    rec = s.panels["record"]
    assert str(tmp_path / "rec") in rec.gui_intro.content
    assert "GA1 tuning" in rec.describe() and "replayed trial" in rec.describe()
    out = rec.record()
    assert out.parent == tmp_path / "rec" and out.name == f"scene-{s.bundle.scene_id}.rrd"
    assert got == [(out.name, out.stat().st_size)]
    paths, rows, cols = _rows(out)
    k = len(s.top())
    assert {f"/world/candidates/rank_{r:02d}" for r in range(k)} <= paths
    assert f"/world/candidates/rank_{k:02d}" not in paths  # only what is shown
    from test_record import _bar_scores

    assert len(_bar_scores(out, "/ranking/em1_lite")) == len(s.candidates)  # the whole ranking
    assert {"/world/cameras/view_00", f"/world/clouds/view_{s.view_id:02d}"} <= paths
    assert any("em_rank" in c for c in cols["/world/candidates/rank_00"])
    assert rows[("/world/tune/ga1/hand/palm", "iteration")] == 7
    n = s.panels["replay"].recording.n_frames
    assert rows[("/world/trials/replay/hand/palm", "sim_time")] == n
    again = rec.record()  # the same name: a new file, and the notice says so
    assert again.name == f"scene-{s.bundle.scene_id}-2.rrd" and out.stat().st_size > 0
    assert again.name in s.notices[-1].body and "not overwritten" in s.notices[-1].body


@pytest.mark.parametrize("name", ["../../escape.rrd", "escape.txt"])
def test_record_refuses_a_name_that_is_not_a_bare_rrd_file(app, tmp_path, monkeypatch, name):
    monkeypatch.setattr(app, "record_dir", tmp_path / "rec", raising=False)
    s = app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.panels["record"].gui_path.value = name
    assert s.guard("Record", s.panels["record"].record) is None
    assert s.notices[-1].error and repr(name) in s.notices[-1].body
    assert not (tmp_path / "rec").exists() or not list((tmp_path / "rec").iterdir())


def test_record_defaults_to_a_recordings_folder_in_the_working_directory(
    app, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(app, "record_dir", None, raising=False)
    rec = app.session_for_test().panels["record"]
    assert rec.folder == tmp_path / "recordings" and str(rec.folder) in rec.gui_intro.content


@pytest.fixture(scope="module")
def bundled_app(tmp_path_factory):
    demo_data_or_skip()
    em = tmp_path_factory.mktemp("tr-em2")
    save_lite_checkpoint(em)
    a = App(DEMO_DATA, em, "browse", port=free_port())
    yield a
    a.stop()


def test_simulate_tuned_grasp_then_replay_it(bundled_app):
    s, tune = _tuning_session(bundled_app)
    tune.gui_ga["iterations"].value = "3"
    tune.run(animate_s=0.0)
    out = tune.simulate()
    assert "| tuned |" in tune.gui_result.content and out["tuned"] == tune.tuned_trial["outcome"]
    replay = s.panels["replay"]
    if not hasattr(type(replay), "show_trial"):
        assert tune.replay_tuned() is False and "show_trial" in tune.gui_result.content
    elif tune.tuned_trial["recording"] is not None:  # the real Replay panel shows it
        assert tune.replay_tuned() is True and replay.title == tune.tuned_trial["title"]
        assert replay.recording is tune.tuned_trial["recording"]
    shown = []

    def show_trial(recording, title, outcome, cause, waypoints=None):
        shown.append((recording, title, outcome, cause, waypoints))

    replay.show_trial = show_trial
    assert tune.replay_tuned() is True
    rec, title, outcome, _cause, w = shown[0]
    assert rec is tune.tuned_trial["recording"] and outcome == out["tuned"]
    assert title.startswith("GA1-tuned grasp")
    np.testing.assert_allclose(w[:, :3], tune.path_world[-1][:, :3])
