"""The Replay workspace: the trial timeline library (``ddg.sim._timeline``) on the bundled demo
store's recordings, the panel server-side, and one browser run (play advances, plots have data).
"""

from __future__ import annotations

import dataclasses
import re
import time

import numpy as np
import pytest

from ddg.errors import DdgError
from ddg.sim import (
    CAUSE_TEXT,
    CAUSES,
    OUTCOMES,
    PHASES,
    TrialConfig,
    TrialRecording,
    cause_moment,
    explain_cause,
    finger_contacts,
    frame_finger_table,
    object_lift,
    phase_names,
    phase_spans,
    precheck_sweep,
    table_contacts,
    timeline_label,
)
from ddg_viz._defaults import DEMO_DATA

pytestmark = pytest.mark.skipif(
    not (DEMO_DATA / "meta" / "info.json").is_file(), reason=f"no bundled demo store {DEMO_DATA}"
)
SCENE = "mug_021-0"
"""A demo scene with every failure cause but dropped_in_hold, whose model builds in ~1 s."""


@pytest.fixture(scope="module")
def demo():
    """(dataset, SceneBundle of SCENE, hand, {cause or 'success': [(candidate, recording)]})."""
    from ddg.data import Dataset
    from ddg_viz._hands import hand
    from ddg_viz._scene_data import SceneBundle

    ds = Dataset.open(DEMO_DATA)
    b = SceneBundle(ds, SCENE)
    c = b.candidates
    by: dict[str, list] = {}
    for i in range(len(c)):
        rec = ds.grasp_arrays(int(c.grasp_id[i]))["recording"]
        by.setdefault(c.cause[i] or "success", []).append((i, rec))
    return ds, b, hand("dlr2"), by


# -- library ---------------------------------------------------------------------------------


def test_every_cause_has_a_sentence():
    assert set(CAUSE_TEXT) == set(CAUSES)
    assert all(len(v) > 40 and v.endswith(".") for v in CAUSE_TEXT.values())
    assert explain_cause(None) == ""
    assert "10 cm" in explain_cause("dropped_in_lift")
    with pytest.raises(DdgError, match="unknown failure cause 'slipped'"):
        explain_cause("slipped")


def test_phases_per_frame_and_spans(demo):
    _, _, _, by = demo
    for key, items in by.items():
        for _, rec in items:
            if rec is None:
                assert key == "collided_table"  # a collided trial ran no physics
                continue
            names = phase_names(rec)
            assert names == tuple(PHASES[p] for p in rec.phase)
            spans = phase_spans(rec)
            assert spans[0].start == 0 and spans[-1].stop == rec.n_frames
            assert all(a.stop == b.start for a, b in zip(spans[:-1], spans[1:], strict=True))
            assert [s.index for s in spans] == sorted(s.index for s in spans)
            for s in spans:
                assert set(names[s.start : s.stop]) == {s.name}
                assert s.t0 == pytest.approx(float(rec.time[s.start]))
            got = [s.name for s in spans]
            if key == "success":
                assert got == list(PHASES)
            if key == "no_contact":
                assert "lift" not in got and got[-1] == "close"
    _, rec = by["success"][0]
    k = int(np.flatnonzero(rec.phase == 2)[0])
    label = timeline_label(rec, k)
    assert re.fullmatch(
        rf"t = {rec.time[k]:.2f} s · phase: lift \(3/4\) · frame {k + 1}/{rec.n_frames}", label
    )
    with pytest.raises(DdgError, match="outside the recording"):
        timeline_label(rec, rec.n_frames)


def test_per_finger_force_series_add_up_to_the_contacts(demo):
    _, _, h, by = demo
    _, rec = by["success"][0]
    fc = finger_contacts(rec, h)
    assert fc.fingers == ("palm", "thumb", "fore", "middle", "ring", "little")
    assert fc.force.shape == (rec.n_frames, 6) and fc.count.shape == (rec.n_frames, 6)
    per_frame = np.array([rec.contacts(k)["force"].sum() for k in range(rec.n_frames)])
    np.testing.assert_allclose(fc.force.sum(axis=1), per_frame, rtol=1e-5)
    np.testing.assert_array_equal(fc.count.sum(axis=1), np.diff(rec.contact_offsets))
    assert fc.touching[:, fc.fingers.index("thumb")].any()  # a held object: the thumb presses
    k = int(np.argmax(fc.force.sum(axis=1)))
    rows = frame_finger_table(rec, k, h)
    assert [r["finger"] for r in rows] == [f for j, f in enumerate(fc.fingers) if fc.count[k, j]]
    for r in rows:
        j = fc.fingers.index(r["finger"])
        assert r["force"] == pytest.approx(fc.force[k, j], rel=1e-5)
        assert r["contacts"] == fc.count[k, j] and r["max"] <= r["force"] + 1e-6
        assert all(h.link_finger[h.links.index(n)] == r["finger"] for n in r["links"])
    # a success lifts the object about the lift height; its height series says so
    assert object_lift(rec)[-1] > 0.5 * TrialConfig().lift_height


def test_cause_moments_apply_the_trials_tests(demo):
    _, _, _, by = demo
    cfg = TrialConfig()
    _, rec = by["success"][0]
    assert cause_moment(rec, None) is None
    for _, rec in by["object_pushed"]:
        m = cause_moment(rec, "object_pushed")
        assert rec.phase[m.frame] <= 1  # before (or at the end of) the approach
        moved = np.linalg.norm(rec.object_pose[:, :3] - rec.object_pose[0, :3], axis=1)
        turned = 2 * np.arccos(
            np.clip(np.abs(rec.object_pose[:, 3:] @ rec.object_pose[0, 3:]), 0, 1)
        )
        over = (moved > cfg.push_threshold) | (turned > cfg.push_angle)
        if over[: m.frame + 1].any():  # the first frame over a limit
            assert over[m.frame] and not over[: m.frame].any()
        else:  # pushed between recorded frames: the approach's end
            assert rec.phase[m.frame] == 1 and rec.phase[m.frame - 1] == 0
    for _, rec in by["no_contact"]:
        m = cause_moment(rec, "no_contact")
        last_close = int(np.flatnonzero(rec.phase == 1)[-1])
        assert m.frame <= last_close
        counts = np.diff(rec.contact_offsets)
        assert not counts[m.frame : last_close + 1].any()  # no contact from the moment on
        assert m.frame == 0 or counts[m.frame - 1] > 0 or "no link" in m.reason
    for _, rec in by["dropped_in_lift"]:
        m = cause_moment(rec, "dropped_in_lift")
        assert PHASES[rec.phase[m.frame]] == m.phase == "lift"
        assert m.explanation == CAUSE_TEXT["dropped_in_lift"]
        if "slid" in m.reason:  # the drift test: over the limit here, not before
            ref = int(np.flatnonzero(rec.phase == 1)[-1])
            drift = np.linalg.norm(_in_wrist(rec) - _in_wrist(rec)[ref], axis=1)
            lift = np.flatnonzero(rec.phase == 2)
            assert drift[m.frame] > cfg.drop_distance
            assert np.all(drift[lift[0] : m.frame] <= cfg.drop_distance)
            slid = float(re.search(r"slid ([\d.]+) cm", m.reason).group(1)) / 100
            assert slid == pytest.approx(drift[m.frame], abs=1e-3)
    with pytest.raises(DdgError, match="needs the hand–table contacts"):
        cause_moment(by["success"][0][1], "collided_table")


def _in_wrist(rec: TrialRecording) -> np.ndarray:
    """(F, 3) the object's position in the wrist frame (the trial's drop test), m."""
    from ddg.geometry import quat_to_matrix

    R = quat_to_matrix(rec.wrist[:, 3:].astype(np.float64))
    d = (rec.object_pose[:, :3] - rec.wrist[:, :3]).astype(np.float64)
    return np.einsum("fji,fj->fi", R, d)


def test_precheck_sweep_replays_collided_table(demo):
    _, b, h, by = demo
    c = b.candidates
    i, rec = by["collided_table"][0]
    assert rec is None
    sweep = precheck_sweep(b.scene, c.waypoints[i])
    assert sweep.hit_frame == sweep.recording.n_frames - 1 == sweep.table.first()
    m = cause_moment(sweep.recording, "collided_table", table=sweep.table)
    assert m.frame == sweep.hit_frame and m.phase == "approach"
    tc = sweep.table.frame(m.frame)
    assert len(tc["depth"]) or sweep.table.below[m.frame]
    assert np.all((tc["link"] >= 0) & (tc["link"] < len(h.links)))
    assert np.all(np.diff(sweep.recording.time) > 0)
    # a grasp that passed the precheck sweeps its whole path without touching the table
    j, _ = by["success"][0]
    clear = precheck_sweep(b.scene, c.waypoints[j])
    assert clear.hit_frame is None and clear.table.first() is None
    np.testing.assert_allclose(clear.recording.wrist[-1], c.waypoints[j][-1, :7], atol=1e-5)


def test_table_contacts_are_derived_from_the_recorded_poses(demo):
    _, b, _, by = demo
    _, rec = by["success"][0]
    tab = table_contacts(b.scene, rec)
    assert tab.n_frames == rec.n_frames and np.all(tab.depth >= 0)
    a = rec.to_arrays()
    sunk = dict(a, wrist=a["wrist"].copy())
    sunk["wrist"][:, 2] -= 0.3  # the hand 30 cm lower: inside and under the table
    deep = table_contacts(b.scene, TrialRecording.from_arrays(sunk))
    assert deep.touching[0] and deep.first() == 0
    with pytest.raises(DdgError, match="joints"):
        table_contacts(b.scene, TrialRecording.from_arrays(dict(a, joints=a["joints"][:, :3])))


# -- the panel, server-side ------------------------------------------------------------------


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from test_viz_session import free_port, save_lite_checkpoint

    from ddg_viz import App

    em = tmp_path_factory.mktemp("replay-em")
    save_lite_checkpoint(em)
    a = App(DEMO_DATA, em, "browse", port=free_port())
    yield a
    a.stop()


def _session(app, cause):
    s = app.session_for_test()
    s.open_scene(SCENE)
    c = s.candidates
    i = next(k for k in range(len(c)) if c.cause[k] == cause)
    s.select_candidate(i)
    r = s.panels["replay"]
    r.wait()
    return s, r, i


def test_panel_stored_trial_timeline_plots_and_cause(app):
    s, r, i = _session(app, "dropped_in_lift")
    rec = r.recording
    assert rec is not None and r.frame == 0 and r.table is not None
    assert "t = 0.00 s · phase: approach (1/4)" in r.gui_time.content
    assert "approach" in r.gui_strip.content and "lift" in r.gui_strip.content
    assert "not reached: hold" in r.gui_strip.content
    assert CAUSE_TEXT["dropped_in_lift"] in r.gui_outcome.content
    assert r.gui_jump.visible and not r.gui_jump.disabled and not r.gui_simulate.visible
    for plot in (r.gui_plot_force, r.gui_plot_height, r.gui_plot_touch):
        assert all(len(d) == rec.n_frames + 2 for d in plot.data)  # + the "now" line
    assert [x["label"] for x in r.gui_plot_force.series[1:-1]] == list(r.fingers.fingers)
    assert np.nanmax(r.gui_plot_force.data[1:-1]) > 0
    assert r.gui_plot_touch.series[-2]["label"] == "table"  # derived table contacts
    assert "Table contacts derived from the recorded poses" in r.gui_status.content
    r.jump()
    assert r.frame == r.moment.frame and f"frame {r.frame + 1}/" in r.gui_time.content
    now = r.gui_plot_height.data[-1]
    assert np.isfinite(now).sum() == 2 and r.gui_plot_height.data[0][r.frame + 1] == pytest.approx(
        float(rec.time[r.frame])
    )
    k = int(np.argmax(r.fingers.force.sum(axis=1)))
    r.show_frame(k)
    assert "arrows" in r._nodes and "bases" in r._nodes
    assert "<table" in r.gui_fingers.content and "force N" in r.gui_fingers.content
    r.step(1)
    assert r.frame == min(k + 1, rec.n_frames - 1)
    assert "N" in r.gui_legend.content and "1 cm per 5 N" in r.gui_legend.content


def test_panel_hand_is_see_through_and_hideable(app):
    from ddg_viz.panels.replay import HAND_OPACITY

    s, r, _ = _session(app, None)
    assert r.rig.opacity == pytest.approx(HAND_OPACITY)
    assert all(m.opacity == pytest.approx(HAND_OPACITY) for m in r.rig.meshes)
    r.gui_opacity.value = 0.8
    assert all(m.opacity == pytest.approx(0.8) for m in r.rig.meshes)
    r.gui_hand.value = False
    assert not r.rig.visible and not any(f.visible for f in r.rig.gui_frames)
    r.gui_hand.value = True
    assert r.rig.visible


def test_panel_plays_slowly_by_default(app):
    from ddg_viz.panels.replay import DEFAULT_SPEED, SPEEDS

    s, r, _ = _session(app, None)
    assert r.gui_speed.value == DEFAULT_SPEED and SPEEDS[DEFAULT_SPEED] == 0.25
    r.play()
    time.sleep(1.0)
    r.pause()
    # 1 s at 0.25× is ≈ 0.25 s of the trial: a few frames, not the whole trial
    assert 0.1 < r.time < 0.5 and 2 <= r.frame < r.recording.n_frames // 2


def test_panel_collided_grasp_replays_its_table_precheck(app):
    s, r, _ = _session(app, "collided_table")
    assert r.kinematic and r.recording is not None
    assert r.moment is not None and r.moment.frame == r.recording.n_frames - 1
    assert "kinematic: no physics ran" in r.gui_info.content
    r.jump()
    assert "table" in r._nodes and "table touch" in r._nodes["table_label"].text


def test_panel_simulates_a_proposal_and_show_trial(app):
    s = app.session_for_test()
    s.open_scene(SCENE)
    c = s.candidates
    i = next(k for k in range(len(c)) if c.outcome[k] == "success")
    m = len(c)
    proposal = dataclasses.replace(
        c, grasp_id=np.full(m, -1), outcome=[None] * m, cause=[None] * m, source="proposal"
    )
    s.set_candidates(proposal)
    s.select_candidate(i)
    r = s.panels["replay"]
    assert r.recording is None and r.gui_simulate.visible and "unsimulated" in r.gui_info.content
    out = r.simulate_grasp()
    r.wait()
    assert out["outcome"] in OUTCOMES and r.recording is not None  # replayed (or its precheck)
    assert r.kinematic == (out["outcome"] == "collided") and r.cause == out["cause"]
    assert "simulated now" in r.gui_info.content and not r.gui_simulate.visible
    assert "replay simulate" in s.events
    rec = r.recording
    r.show_trial(rec, "tuned grasp", "success", None)
    assert "tuned grasp" in r.gui_info.content and r.frame == 0 and not r.gui_jump.visible
    with pytest.raises(DdgError, match="no recording"):
        r.show_trial(None, "tuned grasp", "failure", "no_contact")


# -- one browser run -------------------------------------------------------------------------


@pytest.fixture
def fresh_app(tmp_path):
    """An app no server-side test session drew into (those draw into every page's GUI)."""
    from test_viz_session import free_port

    from ddg_viz import App

    a = App(DEMO_DATA, tmp_path, "browse", port=free_port())
    yield a
    a.stop()


@pytest.mark.browser
def test_replay_in_browser(fresh_app):
    from pathlib import Path

    from test_viz_browser import ARGS, CHROMIUM, wait_for

    if not Path(CHROMIUM).exists():
        pytest.skip("needs Debian chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    app = fresh_app
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        page = browser.new_page(viewport={"width": 1440, "height": 900})
        before = set(app.sessions)
        page.goto(f"http://127.0.0.1:{app.server.get_port()}")
        wait_for(lambda: set(app.sessions) - before, timeout=30, what="the page's session")
        s = app.sessions[max(set(app.sessions) - before)]
        wait_for(lambda: s.bundle is not None, timeout=30, what="the first scene")
        gid = next(
            int(g)
            for g, o in zip(s.candidates.grasp_id, s.candidates.outcome, strict=True)
            if o == "success"
        )
        s.open_grasp(gid)
        r = s.panels["replay"]
        # generous timeouts: software WebGL on a shared 2-core machine is slow to settle
        page.get_by_role("tab", name="Replay").first.click(timeout=120_000)
        assert r.recording is not None and r.frame == 0
        page.get_by_role("button", name="Play / pause").click(timeout=120_000)
        wait_for(lambda: r.frame > 0, timeout=60, what="the replay to advance")
        assert len(r.gui_plot_force.data[0]) == r.recording.n_frames + 2
        wait_for(lambda: page.locator(".uplot").count() >= 3, timeout=60, what="three plots")
        assert page.get_by_text("phase:", exact=False).count() >= 1
        r.pause()
        browser.close()
