"""The "Why this score" section: gradient arrows at the wrist, joint bars and the occlusion map
of the selected candidate under the ranking EM (the shipped EMs on the bundled demo store)."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.em import to_camera_frame
from ddg_viz._scorers import GM_LIKELIHOOD


def _session(app):
    s = app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    return s


def test_explain_draws_the_gradient_and_the_occlusion_map_of_the_selected_grasp(shipped_app):
    s = _session(shipped_app)
    s.rerank("emg")
    i = int(s.top(3)[-1])
    s.select_candidate(i)
    why = s.panels["why"]
    r = why.explain()
    assert r["candidate"] == i and r["view_id"] == int(s.candidates.view_id[i])
    sal, world = r["saliency"], r["world"]
    assert sal.score == pytest.approx(s.ranking.scores[i], abs=1e-4)
    T = s.bundle.view(r["view_id"]).T_world_cam
    w_cam = to_camera_frame(s.candidates.waypoints[i], T)
    assert np.allclose(sal.centre, w_cam[-1, :3])
    assert np.allclose(world.centre, s.candidates.waypoints[i][-1, :3], atol=1e-6)
    assert "arrows" in why.nodes and "cloud" in why.nodes  # EM-G: the cloud coloured by cell
    assert f"{sal.score:.3f}" in why.gui_text.content
    assert "Δp per +0.1 rad" in why.gui_bars.content and why.gui_image.visible
    occ = r["occlusion"]
    assert occ.space == "camera" and np.isfinite(occ.drop).sum() >= 4
    s.select_candidate(int(s.top(1)[0]))  # another selection clears the stale explanation
    assert why.result is None and not why.nodes and not why.gui_image.visible


def test_an_image_em_gets_its_map_over_the_em_image(shipped_app):
    s = _session(shipped_app)
    s.rerank("em1_lite")
    why = s.panels["why"]
    r = why.explain()  # nothing selected: the top candidate
    assert r["candidate"] == int(s.top(1)[0])
    assert r["occlusion"].space == "em_image" and "cloud" not in why.nodes
    assert why.gui_image.visible


def test_explaining_without_an_em_ranker_says_which_to_pick(shipped_app):
    s = _session(shipped_app)
    s.rerank(GM_LIKELIHOOD)
    with pytest.raises(Exception, match="needs an EM checkpoint as ranker.*emg"):
        s.panels["why"].explain()
    s.guard("Explain", s.panels["why"].explain)
    assert s.notices and s.notices[-1].error


def test_record_writes_the_why_tabs_saliency(shipped_app):
    """The Record tab writes what Why shows: its arrows, joint bars, map and coloured cloud,
    with the blueprint's saliency views; before Why ran, none of them."""
    from test_record import _bar_scores, _rows

    s = _session(shipped_app)
    s.rerank("emg")
    rec = s.panels["record"]
    rec.gui_path.value = "before_why.rrd"
    plain = rec.record()
    assert not any("/why" in p for p in _rows(plain)[0])
    r = s.panels["why"].explain()
    assert "the Why tab's saliency" in rec.describe()
    rec.gui_path.value = "why.rrd"
    out = rec.record()
    paths, _ = _rows(out)
    assert {"/world/why/arrows", "/why/joints", "/why/occlusion", "/world/why/cloud"} <= paths
    assert np.allclose(_bar_scores(out, "/why/joints"), r["saliency"].d_joints * 0.1, atol=1e-6)
