"""The Scene workspace and the page around it: views named by their role, frustums, images,
candidate glyphs, threshold, selection, checked number input, layouts switched in the page."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.errors import DdgError
from ddg_viz._inputs import checked_number
from ddg_viz.panels.scene import view_label


@pytest.fixture
def s(shipped_app):
    s = shipped_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    return s


@pytest.mark.parametrize(
    ("value", "integer", "says"),
    [
        ("1e9", True, "out of range"),
        ("1.5", True, "not a whole number"),
        (-3, True, "out of range"),
        ("abc", False, "not a number"),
        (float("nan"), False, "not a finite number"),
    ],
)
def test_a_bad_number_is_one_error_naming_field_and_range(value, integer, says):
    with pytest.raises(DdgError, match=says) as e:
        checked_number(value, "Top k", 1, 100, integer)
    assert "Top k" in str(e.value) and "1 to 100" in str(e.value)


def test_a_good_number_passes_with_its_kind():
    assert checked_number("7", "k", 1, 100, True) == 7
    assert isinstance(checked_number(7.0, "k", 1, 100, True), int)
    assert checked_number("0.25", "x", 0, 1) == 0.25


def test_skeleton_follows_the_wrist():
    from ddg.hands import load_hand, skeleton_segments

    h = load_hand("dlr2")
    w = np.concatenate([[0, 0, 0, 1, 0, 0, 0], h.open_config])
    moved = w.copy()
    moved[:3] = [0.1, -0.2, 0.3]
    a, b = skeleton_segments(h, np.stack([w, moved]))
    assert a.shape == b.shape and a.shape[0] >= len(h.links)
    np.testing.assert_allclose(b - a, np.broadcast_to([0.1, -0.2, 0.3], a.shape), atol=1e-9)
    lengths = np.linalg.norm(a[:, 1] - a[:, 0], axis=1)
    assert np.all(lengths > 0.005) and np.all(lengths < 0.2)  # bones of a hand, in metres


def test_views_are_named_by_their_role():
    assert view_label(0, 0) == "0 · I0, proposing"
    assert view_label(13, 7) == "13 · EM view of 7 grasps"
    assert view_label(4, 0) == "4"


def test_only_the_shown_views_frustum_is_drawn_until_asked(s):
    sc = s.panels["scene"]
    frustums = {k: h for k, h in sc.nodes.items() if k.startswith("frustums/")}
    assert len(frustums) == len(s.bundle.views) > 1
    assert [k for k, h in frustums.items() if h.visible] == [f"frustums/{s.view_id}"]
    sc.gui_all_frustums.value = True
    sc.style_frustums()
    assert all(h.visible for h in frustums.values())
    paired = next(o for o in sc.gui_view.options if "EM view of" in o)
    assert int(paired.split(" ")[0]) in s.bundle.view_ids


def test_view_images_show_the_shown_views_depth_and_em_input(s):
    sc = s.panels["scene"]
    depth, em = sc.gui_depth.image, sc.gui_em_image.image
    assert depth.shape == (224, 224, 3) and em.shape == (224, 224, 3)
    assert depth.std() > 5 and em.std() > 5  # not blank
    other = next(v for v in s.bundle.view_ids if v != s.view_id)
    s.select_view(other)
    assert not np.array_equal(sc.gui_depth.image, depth)


def test_candidates_become_skeletons_beyond_a_few_and_the_selected_stays_a_mesh(s):
    gm = s.panels["gm"]
    assert gm.gui_glyph.value == "auto"
    gm.gui_k.value = 30
    gm.on_rank()
    assert len(gm.shown) == 30
    assert [h.name for h in gm.hands] == ["/gm/skeletons"]
    pick = int(s.top(40)[35])  # outside the top 30
    s.select_candidate(pick)
    assert pick in gm.shown and f"/gm/candidates/{pick}" in [h.name for h in gm.hands]
    assert gm.gui_pick.value.startswith(f"#{pick} ") and "(selected)" in gm.gui_pick.value
    assert f"#{pick}" in s.gui_selection.content


def test_the_threshold_hides_low_scores(s):
    gm = s.panels["gm"]
    gm.gui_k.value = 100
    scores = np.asarray(s.ranking.scores)
    assert s.app.is_em(s.ranking.scorer)
    gm.gui_threshold.value = 0.5
    gm.on_rank()
    assert len(gm.shown) == int((scores >= 0.5).sum()) < 100


def test_paired_view_button_shows_the_candidates_em_view(s):
    c = s.candidates
    i = int(np.flatnonzero(c.view_id != s.view_id)[0])
    s.select_candidate(i)
    gm = s.panels["gm"]
    assert not gm.gui_paired.disabled and str(int(c.view_id[i])) in gm.gui_paired.label
    gm.show_paired_view()
    assert s.view_id == int(c.view_id[i])
    assert s.panels["scene"].gui_view.value.split(" ")[0] == str(s.view_id)
    assert "proposed from view 0" in gm.gui_facts.content


def test_switching_layout_in_the_page_keeps_scene_and_grasp(s):
    i = int(s.top(1)[0])
    s.select_candidate(i)
    gid, scene = int(s.candidates.grasp_id[i]), s.bundle.scene_id
    s.apply_layout("debug-failure")
    assert s.layout.name == "debug-failure" and s.bundle.scene_id == scene
    assert int(s.candidates.grasp_id[s.selected]) == gid
    assert s.panels["gm"].gui_colour.value == "outcome"
    assert list(s.tabs)[0] == "Replay"  # the layout's workspace comes first


def test_notices_close_instead_of_piling_up(s):
    class Note:
        removed = False

        def remove(self):
            self.removed = True

    notes = []
    s.api.add_notification = lambda *a, **k: notes.append(Note()) or notes[-1]
    for k in range(6):
        s.notify("n", str(k))
    assert sum(not n.removed for n in notes) == 3


def test_propose_with_gm2_makes_its_proposals_the_candidates(s):
    gm = s.panels["gm"]
    assert set(gm.gui_gm.options) == {"GM1", "GM2"}
    gm.gui_gm.value = "GM2"
    c = gm.propose()
    assert c.source == "GM2 live" and 0 < len(c) <= 10 * 50
    assert np.bincount(c.grasp_type).max() <= 50  # the paper's DS2: up to 50 per grasp type
    assert s.candidates is c and "@v" in c.proposals.model_names[0]  # GM2's view models
    assert s.app.gm("gm2") is s.app.gm("gm2")  # learned or loaded once per process
