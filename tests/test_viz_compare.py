"""The Compare workspace: the library's rank curves, ROC and confusion (hand-checked), and the
panel on the tiny demo store, the bundled one and in a browser."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from test_viz_session import demo_data_or_skip, free_port, save_lite_checkpoint

from ddg.errors import DdgError
from ddg.eval import (
    OPTIMAL,
    SetScoreCache,
    checkpoint_scene_scorer,
    em_quality,
    filtered_sample,
    framing_distance,
    rank_curves,
    roc_auc,
    roc_curve,
    sample_scenes,
    score_set,
    set_rank_curves,
    side_by_side_offsets,
)
from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA

# -- library ---------------------------------------------------------------------------------


def test_rank_curves_for_several_scorers_on_one_scene():
    success = np.array([0, 1, 1, 0, np.nan])
    scores = {
        "a": np.array([5.0, 4, 3, 2, 1]),  # order 0 1 2 3 4: 0 1 1 0 ?
        "b": np.array([0.1, 0.9, 0.8, 0.2, 0.3]),  # order 1 2 4 3 0: 1 1 ? 0 0
    }
    c = rank_curves(success, scores, k_max=6)
    assert set(c) == {"a", "b", OPTIMAL}
    np.testing.assert_allclose(c["a"].success_at_rank, [0, 1, 1, 0, np.nan, np.nan])
    np.testing.assert_allclose(c["a"].precision_at_k, [0, 1 / 2, 2 / 3, 2 / 4, 2 / 5, np.nan])
    np.testing.assert_allclose(c["b"].success_at_rank[:5], [1, 1, np.nan, 0, 0])
    np.testing.assert_allclose(c["b"].precision_at_k[:5], [1, 1, 2 / 3, 2 / 4, 2 / 5])
    np.testing.assert_allclose(c[OPTIMAL].precision_at_k[:3], [1, 1, 2 / 3])
    assert c["a"].scenes == 1
    with pytest.raises(DdgError, match="shape"):
        rank_curves(success, {"a": np.zeros(3)}, 4)


def test_roc_and_confusion_on_a_hand_made_example():
    # successes score 0.9, 0.6, 0.6; failures 0.8, 0.6, 0.2, 0.1 (one tie across classes)
    score = np.array([0.9, 0.8, 0.6, 0.6, 0.6, 0.2, 0.1])
    success = np.array([1, 0, 1, 1, 0, 0, 0], bool)
    fpr, tpr, thr = roc_curve(score, success)
    np.testing.assert_allclose(fpr, [0, 0, 1 / 4, 2 / 4, 3 / 4, 1])
    np.testing.assert_allclose(tpr, [0, 1 / 3, 1 / 3, 1, 1, 1])
    np.testing.assert_allclose(thr, [np.inf, 0.9, 0.8, 0.6, 0.2, 0.1])
    # pairs (s, f): 0.9 beats all 4; each 0.6 beats 0.2, 0.1, ties 0.6 (half), loses to 0.8
    auc = (4 + 2 * 2.5) / 12
    assert np.trapezoid(tpr, fpr) == pytest.approx(auc) == roc_auc(score, success)
    q = em_quality(score, success.astype(float), threshold=0.5)
    # called success: 0.9 0.8 0.6 0.6 0.6 → TP 3, FP 2; called failure: 0.2 0.1 → TN 2, FN 0
    assert (q["tp"], q["fp"], q["tn"], q["fn"], q["n"]) == (3, 2, 2, 0, 7)
    assert q["accuracy"] == pytest.approx(5 / 7)
    assert q["balanced_accuracy"] == pytest.approx(0.5 * (1 + 2 / 4))
    assert q["roc_auc"] == pytest.approx(auc)
    # no score or no outcome: left out
    q2 = em_quality(np.r_[score, np.nan, 0.7], np.r_[success, 1, np.nan].astype(float))
    assert q2["n"] == 7 and q2["tp"] == 3


def test_sample_scenes_is_bounded_deterministic_and_stable_under_a_narrower_filter():
    ids = [f"s{i:03d}" for i in range(50)]
    a = sample_scenes(ids, 10)
    assert len(a) == 10 and a == sorted(a) and a == sample_scenes(list(reversed(ids)), 10)
    narrower = [s for s in ids if s in a[:5] or int(s[1:]) % 2]
    assert set(a[:5]) <= set(sample_scenes(narrower, 10))
    assert sample_scenes(ids[:3], 10) == ids[:3]
    with pytest.raises(DdgError, match="max_scenes"):
        sample_scenes(ids, 0)


@pytest.fixture(scope="module")
def demo_ds():
    from ddg.data import Dataset

    demo_data_or_skip()
    with Dataset.open(DEMO_DATA) as ds:
        yield ds


def test_set_curves_of_a_one_scene_set_are_the_scene_curves(demo_ds):
    sid = demo_ds.grasps(None, ["scene_id"], limit=1).column("scene_id")[0].as_py()
    sample = filtered_sample(demo_ds, f"scene_id = '{sid}'", 8)
    assert sample.scene_ids == (sid,) and sample.n_scenes == 1 and len(sample) == 100
    scores = {"GM": sample.columns["likelihood"], "EM1": sample.columns["em1"]}
    got = set_rank_curves(sample, scores, 20)
    want = rank_curves(sample.success, scores, 20)
    for n in ("GM", "EM1", OPTIMAL):
        np.testing.assert_allclose(got[n].precision_at_k, want[n].precision_at_k)
        np.testing.assert_allclose(got[n].success_at_rank, want[n].success_at_rank)
    assert got[OPTIMAL].precision_at_k[0] == 1.0  # the scene has a success
    with pytest.raises(DdgError, match="bogus"):
        filtered_sample(demo_ds, "bogus = 1", 8)


def test_set_sample_is_bounded_and_every_scorer_ranks_the_filtered_grasps(demo_ds):
    sample = filtered_sample(demo_ds, "outcome <> 'collided'", 3)
    assert len(sample.scene_ids) == 3 and sample.n_scenes == 8
    assert "3 of 8 scenes" in sample.describe()
    assert not any(o == "collided" for o in sample.columns["outcome"])
    gid = sample.columns["grasp_id"]
    for sel in sample.groups:  # grasp-id order within each scene: the viewer's order
        assert np.all(np.diff(gid[sel]) > 0)
    rng = np.random.default_rng(0)
    curves = set_rank_curves(
        sample, {"GM": sample.columns["likelihood"], "random": rng.random(len(sample))}, 10
    )
    assert curves["GM"].scenes == 3
    for c in curves.values():
        assert np.all((c.precision_at_k >= 0) & (c.precision_at_k <= 1))
    assert np.all(curves[OPTIMAL].precision_at_k >= curves["GM"].precision_at_k - 1e-12)


def test_score_set_calls_each_scene_once_and_stops_when_cancelled(demo_ds):
    sample = filtered_sample(demo_ds, None, 3)
    seen, ticks = [], []

    def scorer(sid, gids, vids, types):
        seen.append(sid)
        return gids.astype(float)

    out = score_set(sample, scorer, lambda d, t: ticks.append((d, t)))
    np.testing.assert_array_equal(out, sample.columns["grasp_id"])
    assert seen == list(sample.scene_ids) and ticks[-1] == (3, 3)
    stop = threading.Event()
    stop.set()
    assert score_set(sample, scorer, cancel=stop) is None
    with pytest.raises(DdgError, match="scores for"):
        score_set(sample, lambda *a: np.zeros(1))


def test_checkpoint_scene_scorer_scores_as_the_em_was_trained(demo_ds, tmp_path):
    """Each grasp on its own view, from that view's stored depth PNG, its waypoints in the
    camera frame as the store writes them (``in_view_frame``, the training convention)."""
    from ddg.em._store_source import in_view_frame
    from ddg_viz._scene_data import SceneBundle
    from ddg_viz._scorers import load_checkpoint_scorer

    ranker = load_checkpoint_scorer(save_lite_checkpoint(tmp_path), "dlr2").ranker
    sid = demo_ds.grasps(None, ["scene_id"], limit=1).column("scene_id")[0].as_py()
    sample = filtered_sample(demo_ds, f"scene_id = '{sid}' AND view_id < 4", 1)
    got = score_set(sample, checkpoint_scene_scorer(demo_ds, ranker))
    b = SceneBundle(demo_ds, sid)
    c = b.candidates
    want = np.full(len(sample), np.nan)
    pairs = zip(sample.columns["grasp_id"], sample.columns["view_id"], strict=True)
    for k, (g, v) in enumerate(pairs):
        i = int(np.flatnonzero(c.grasp_id == g)[0])
        w_cam = in_view_frame(c.waypoints[i : i + 1], b.view(int(v)))
        feats = ranker.image_features(b.em_image(int(v)))
        want[k] = ranker.score(feats, w_cam, c.grasp_type[i : i + 1])[0]
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)


def test_set_score_cache_keeps_scores_per_filter_and_scorer(demo_ds):
    cache = SetScoreCache(size=2)
    a = cache.sample(demo_ds, "split = 'test'", 2)
    assert cache.sample(demo_ds, "split = 'test'", 2) is a
    assert cache.get(a, "x") is None
    cache.put(a, "x", np.ones(len(a)))
    assert set(cache.known(a)) == {"x"}
    b = cache.sample(demo_ds, "split = 'train'", 2)
    assert cache.get(b, "x") is None and b is not a


def test_side_by_side_offsets_separate_the_copies_across_the_view():
    pts = np.array([[0.0, 0, 0], [0.2, 0, 0], [0.1, 0.1, 0.1]])
    left, right, width = side_by_side_offsets(pts, view_dir=(0.0, 1.0, 0.0))  # looking +y
    right_dir = np.cross((0, 1, 0), (0, 0, 1))  # +x
    assert np.dot(right - left, right_dir) > 0.2  # wider than one copy: no overlap
    assert np.allclose(left, -right) and width > 0.4
    d = framing_distance(width, 0.1, np.deg2rad(50), 1.0)
    assert d * np.tan(np.deg2rad(25)) * 2 > width  # the pair fits across the view
    with pytest.raises(DdgError):
        framing_distance(1.0, 1.0, 0.0, 1.0)


# -- panel, server side ----------------------------------------------------------------------


def _visible(handles) -> list[bool]:
    return [bool(h.visible) for h in handles]


def test_side_by_side_draws_two_top_k_and_hides_the_scenes_own(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    cp, gm, scene = s.panels["compare"], s.panels["gm"], s.panels["scene"]
    assert not cp.gui_side.value and cp.copy_hands == {"gm": [], "em": []}  # browse layout
    s.rerank("em1_lite")
    cp.gui_k.value = 5
    cp.set_side_by_side(True)
    assert [len(v) for v in cp.copy_hands.values()] == [5, 5]
    assert cp.labels["gm"].text == "GM likelihood top 5"
    assert cp.labels["em"].text == "em1_lite top 5"
    assert not any(_visible(gm.hands)) and not scene.nodes["cloud"].visible
    # each copy's hands are its order's top k, coloured by stored outcome
    c = s.candidates
    top_em = [int(i) for i in np.argsort(-s.ranking.scores, kind="stable")[:5]]
    assert [int(h.name.rsplit("/", 1)[1]) for h in cp.copy_hands["em"]] == top_em
    from ddg_viz._colors import OUTCOME_RGB

    assert tuple(cp.copy_hands["em"][0].color) == OUTCOME_RGB[c.outcome[top_em[0]]]
    shift = np.asarray(cp.copy_nodes["em"].position) - np.asarray(cp.copy_nodes["gm"].position)
    assert np.linalg.norm(shift) > 0.05  # apart, not on top of each other
    s.select_candidate(top_em[0])  # the GM panel redraws its hands: hidden again after
    assert not any(_visible(gm.hands))
    assert cp.copy_hands["em"][0].opacity > 0.9
    s.open_scene(s.panels["browse"].scene_ids[1])  # a new scene's layers are hidden too
    assert not any(_visible(gm.hands)) and not scene.nodes["cloud"].visible
    assert [len(v) for v in cp.copy_hands.values()] == [5, 5]
    cp.set_side_by_side(False)
    assert all(_visible(gm.hands)) and scene.nodes["cloud"].visible
    assert not scene.nodes["mesh"].visible  # back as its own checkbox says (off)
    assert cp.copy_nodes == {} and cp.copy_hands == {"gm": [], "em": []}


def test_gm_likelihood_ranker_shows_no_em_copy(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("GM likelihood")
    cp = s.panels["compare"]
    cp.set_side_by_side(True)
    assert len(cp.copy_hands["gm"]) == min(int(cp.gui_k.value), len(s.candidates))
    assert cp.copy_hands["em"] == [] and "em/cloud" not in cp.copy_nodes
    assert "not an EM" in cp.labels["em"].text
    html = cp.gui_table.content
    assert "not an EM" in html and 'colspan="4"' not in html and "score" not in html
    assert html.count("<tr>") == len(cp.copy_hands["gm"])  # one GM order, not two copies
    assert "not an EM" in cp.gui_summary.content


def test_ranks_table_is_coloured_html_with_both_orders(tiny_app):
    from ddg_viz._colors import OUTCOME_RGB

    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    html = s.panels["compare"].gui_table.content
    k = min(int(s.panels["compare"].gui_k.value), len(s.candidates))
    assert html.count("<tr>") == k and "table-layout:fixed" in html and "width:100%" in html
    assert "em1_lite" in html and "score" in html
    for o in set(s.candidates.outcome):
        assert f"rgb{OUTCOME_RGB[o]}" in html


def test_scene_curves_cover_every_scorer(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    cp = s.panels["compare"]
    cp.set_side_by_side(True)  # the checkpoints are scored while the workspace is in use
    cp._scene_worker.join(timeout=120)
    assert set(cp.rank_curves) == {*tiny_app.scorer_names(), OPTIMAL}
    labels = [x["label"] for x in cp.gui_scene_prec.series[1:]]
    assert labels == [*tiny_app.scorer_names(), OPTIMAL]
    assert cp.gui_scene_prec.scales["y"]["range"] == [0, 1]
    assert cp.gui_scene_prec.legend["show"]
    assert np.isfinite(cp.gui_scene_prec.data[labels.index("em1_lite") + 1][0])


def test_filtered_set_curves_include_the_checkpoint_and_its_roc(bundled_app):
    s = bundled_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    cp = s.panels["compare"]
    cp.gui_max_scenes.value = 2
    t0 = time.perf_counter()
    cp.compute_set(wait=True)
    first = time.perf_counter() - t0
    names = bundled_app.scorer_names()
    assert "em1_lite" in names and "EM1 (stored)" in names
    assert set(cp.set_curves) == {*names, OPTIMAL}
    assert cp.set_curves["em1_lite"].scenes == 2
    k = names.index("em1_lite") + 1
    assert np.isfinite(cp.gui_set_prec.data[k]).all()
    assert "2 of 8 scenes" in cp.gui_set_prec.title and "2 of 8 scenes" in cp.gui_set_status.content
    q = cp.set_quality
    assert q["n"] == 200 and q["tp"] + q["fp"] + q["tn"] + q["fn"] == 200
    assert "AUC" in cp.gui_roc.series[1]["label"] and "TP" in cp.gui_confusion.content
    # cached per (filter, scorer): a second page gets it at once
    t = bundled_app.session_for_test()
    t.open_scene(t.panels["browse"].scene_ids[0])
    t.panels["compare"].gui_max_scenes.value = 2
    t0 = time.perf_counter()
    t.panels["compare"].compute_set(wait=True)
    assert time.perf_counter() - t0 < max(0.5, first / 4)
    # GM likelihood: no ROC, and it says why
    s.rerank("GM likelihood")
    assert cp.set_quality is None and "not an EM" in cp.gui_confusion.content


def test_a_bad_filter_or_max_scenes_is_a_notification(tiny_app):
    s = tiny_app.session_for_test()
    cp = s.panels["compare"]
    cp.gui_max_scenes.value = 0
    assert s.guard("Filtered set", cp.compute_set) is None
    assert s.notices[-1].error and "Max scenes" in s.notices[-1].body
    cp.gui_max_scenes.value = 2
    s.panels["browse"].filters = {"object_id": "x"}
    s.panels["browse"].where = lambda: "nope = 1"
    assert s.guard("Filtered set", cp.compute_set) is None
    assert s.notices[-1].error and "nope" in s.notices[-1].body


# -- browser ---------------------------------------------------------------------------------


@pytest.fixture
def page_app(em_dir):
    """A fresh app: server-side test sessions draw into the whole server, so a page of a
    shared app would show their widgets too."""
    demo_data_or_skip()
    a = App(DEMO_DATA, em_dir, "browse", port=free_port())
    yield a
    a.stop()


@pytest.mark.browser
def test_compare_tab_in_a_browser(page_app):
    bundled = page_app
    from pathlib import Path

    chromium = Path("/usr/bin/chromium")
    if not chromium.exists():
        pytest.skip("needs Debian chromium at /usr/bin/chromium")
    sync_api = pytest.importorskip("playwright.sync_api")
    from test_viz_browser import ARGS, pick, wait_for

    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(chromium), args=ARGS)
        try:
            page = browser.new_page(viewport={"width": 1440, "height": 900})
            before = set(bundled.sessions)
            page.goto(f"http://127.0.0.1:{bundled.server.get_port()}")
            page.get_by_role("button", name="Open scene").wait_for(timeout=30_000)
            wait_for(lambda: set(bundled.sessions) - before, what="the page's session")
            s = bundled.sessions[max(set(bundled.sessions) - before)]
            wait_for(lambda: s.bundle is not None, timeout=30, what="the first scene")
            page.get_by_role("tab", name="Compare").click()
            pick(page, "Ranker", "EM1 (stored)")
            cp = s.panels["compare"]
            wait_for(lambda: s.ranking.scorer == "EM1 (stored)", timeout=30, what="re-ranking")
            wait_for(
                lambda: "EM1 (stored) top" in getattr(cp.labels.get("em"), "text", ""),
                what="the side-by-side copies",
            )
            assert cp.gui_side.value  # using the Ranker put the workspace's 3D on
            assert len(cp.copy_hands["em"]) == len(cp.copy_hands["gm"]) > 0
            # viser renders the panel twice (one copy hidden): look at the visible one
            page.locator("th:visible", has_text="EM1 (stored)").first.wait_for(timeout=60_000)
            assert page.locator("td:visible", has_text="success").count() > 0  # coloured cells
            wait_for(lambda: not any(h.visible for h in s.panels["gm"].hands), what="hiding")
        finally:
            browser.close()
