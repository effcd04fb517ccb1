"""Server-side tests of the viser app: sessions, panels and bad input, without a browser."""

from __future__ import annotations

import json
import shutil
import socket
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from ddg.errors import DdgError
from ddg_viz import App, load_layout
from ddg_viz._defaults import DEMO_DATA
from ddg_viz._layout import available
from ddg_viz.app import is_loopback


def demo_data_or_skip() -> Path:
    """The bundled demo store's folder; skips the calling test or fixture when it is absent."""
    if not (DEMO_DATA / "meta" / "info.json").is_file():
        pytest.skip(f"no bundled demo store at {DEMO_DATA}")
    return DEMO_DATA


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def save_lite_checkpoint(folder: Path, hand_name: str = "dlr2", stem: str = "em1_lite") -> Path:
    """An untrained EM1 lite checkpoint for ``hand_name``: ``folder/<stem>.safetensors``."""
    from ddg.em import EMConfig, build_model, save_checkpoint
    from ddg.hands import load_hand

    config = EMConfig.for_hand(load_hand(hand_name), arch="em1", preset="lite")
    meta = {"note": "untrained, for the viewer tests"}
    return save_checkpoint(folder / f"{stem}.safetensors", build_model(config), config, meta)


def test_open_scene_creates_layers(tiny_app):
    s = tiny_app.session_for_test()
    sid = s.panels["browse"].scene_ids[0]
    s.open_scene(sid)
    assert s.bundle.scene_id == sid
    scene = s.panels["scene"]
    assert "cloud" in scene.nodes and any(k.startswith("frustums/") for k in scene.nodes)
    assert not scene.nodes["mesh"].visible  # the robot sees only the cloud
    gm = s.panels["gm"]
    assert len(gm.shown) == min(s.layout.top_k, len(s.candidates))
    assert len(gm.hands) >= 1  # meshes up to MESH_MAX, one skeleton line set beyond
    assert len(s.bundle.cloud(s.view_id)) > 100


def test_select_grasp_loads_replay_and_plays(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    i = next(k for k in range(len(s.candidates)) if s.candidates.outcome[k] != "collided")
    s.select_candidate(i)
    r = s.panels["replay"]
    assert r.recording is not None and r.frame == 0
    r.play()
    time.sleep(0.3)
    r.pause()
    assert r.frame > 0 and r.updates > 1
    assert s.candidate_facts(i)["outcome"] == s.candidates.outcome[i]


def test_em_checkpoint_is_offered_as_a_ranker(tiny_app):
    s = tiny_app.session_for_test()
    assert "em1_lite" in tiny_app.scorer_names() and tiny_app.scorer("em1_lite").tunable
    assert "em1_lite" in s.panels["compare"].gui_scorer.options


def test_rerank_with_em_checkpoint_scores_each_grasp_on_its_view(tiny_app):
    from ddg.em import to_camera_frame

    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    c, r = s.candidates, s.ranking
    assert r.scorer == "em1_lite" and r.history[-1] == "em1_lite"
    assert np.all((r.scores > 0) & (r.scores < 1))
    v = int(c.view_id[0])
    sel = np.flatnonzero(c.view_id == v)
    direct = tiny_app.scorer("em1_lite").ranker.score(
        s.bundle.em_image(v),
        to_camera_frame(c.waypoints[sel], s.bundle.view(v).T_world_cam),
        c.grasp_type[sel],
    )
    np.testing.assert_allclose(r.scores[sel], direct, rtol=1e-5)
    assert s.candidate_facts(0)["em_score"] == pytest.approx(r.scores[0])
    assert np.isfinite(s.panels["compare"].curves["optimal"][0])


def test_tune_ga1_starts_at_the_em_top_grasp_through_ddg_opt(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[1])
    s.rerank("em1_lite")
    tune = s.panels["tune"]
    res = tune.run(animate_s=0.0)
    assert res.method == "ga1" and res.n_iterations == 50 and len(res.scores) == 51
    assert tune.start == int(s.top(1)[0])
    np.testing.assert_allclose(tune.path_world[0], s.candidates.waypoints[tune.start], atol=1e-9)
    assert res.score >= res.start_score - 1e-6
    assert len(tune.gui_plot.data[1]) == 51 and tune.gui_iter.value == 50
    assert "tune GA1" in s.events


def test_tune_sa_on_the_selected_grasp_uses_the_panel_parameters(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    s.select_candidate(3)
    tune = s.panels["tune"]
    tune.gui_method.value = "SA3"
    tune.gui_sa["iterations"].value = 2
    tune.gui_sa["sigma_position"].value = 0.01
    res = tune.run(animate_s=0.0)
    assert res.method == "sa3" and 1 <= res.n_iterations <= 2 and tune.start == 3
    assert res.score >= res.start_score


def test_tune_rejects_an_out_of_range_parameter_with_a_notification(tiny_app):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    tune = s.panels["tune"]
    tune.gui_ga["lr_joint"].value = -1.0
    assert s.guard("Tune", tune.run, 0.0) is None
    assert s.notices[-1].error and "lr_joint" in s.notices[-1].body
    assert tune.result is None


def test_tune_with_gm_likelihood_says_it_needs_an_em_checkpoint(tiny_app, demo_store):
    s = tiny_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("GM likelihood")
    s.guard("Tune", s.panels["tune"].run, 0.0)
    assert s.notices[-1].error and "EM checkpoint" in s.notices[-1].body
    assert "em1_lite" in s.notices[-1].body  # says which one to pick
    bare = App(demo_store, None, "browse", port=free_port())
    try:
        t = bare.session_for_test()
        t.open_scene(t.panels["browse"].scene_ids[0])
        t.guard("Tune", t.panels["tune"].run, 0.0)
        assert "--em" in t.notices[-1].body
    finally:
        bare.stop()


def test_simulate_tuned_grasp_shows_original_and_tuned_side_by_side(bundled_app):
    s = bundled_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("em1_lite")
    tune = s.panels["tune"]
    tune.gui_ga["iterations"].value = 5
    res = tune.run(animate_s=0.0)
    out = tune.simulate()
    assert out["original"] == s.candidates.outcome[tune.start]
    assert out["tuned"] in ("success", "failure", "collided")
    assert out["em"] == (res.start_score, res.score)
    assert "| original |" in tune.gui_result.content and "| tuned |" in tune.gui_result.content


def test_two_sessions_keep_independent_selections(tiny_app):
    a, b = tiny_app.session_for_test(), tiny_app.session_for_test()
    ids = a.panels["browse"].scene_ids
    a.open_scene(ids[0])
    b.open_scene(ids[1])
    a.select_candidate(1)
    assert a.bundle.scene_id != b.bundle.scene_id
    assert a.selected == 1 and b.selected is None


def test_browse_filter_counts_and_escapes_quotes(tiny_app):
    s = tiny_app.session_for_test()
    br = s.panels["browse"]
    total = br.counts["grasps"]
    br.filters = {"outcome": "success"}
    br.refresh()
    assert 0 < br.counts["grasps"] < total
    br.filters = {"object_id": "x' OR 1=1 --"}
    br.refresh()  # quoted as a literal: matches nothing, breaks nothing
    assert br.counts["grasps"] == 0


def test_missing_data_directory_is_a_notification(tmp_path):
    a = App(tmp_path / "nope", None, "browse", port=free_port())
    try:
        s = a.session_for_test()
        assert a.dataset is None and "nope" in a.errors[0][1]
        assert "No data" in s.panels["browse"].gui_status.content
        s.guard("Open scene", s.open_scene, "x-1")
        assert s.notices[-1].error
    finally:
        a.stop()


def test_newer_store_format_is_a_notification(demo_store, tmp_path):
    root = tmp_path / "newer"
    shutil.copytree(demo_store, root)
    info = json.loads((root / "meta/info.json").read_text())
    info["format_version"] = 99
    (root / "meta/info.json").write_text(json.dumps(info))
    a = App(root, None, "browse", port=free_port())
    try:
        assert a.dataset is None and "99" in a.errors[0][1] or "version" in a.errors[0][1]
    finally:
        a.stop()


def test_checkpoint_for_another_hand_is_a_notification(demo_store, em_dir, tmp_path):
    shutil.copy(em_dir / "em1_lite.safetensors", tmp_path / "em1_lite.safetensors")
    shutil.copy(em_dir / "em1_lite.json", tmp_path / "em1_lite.json")
    save_lite_checkpoint(tmp_path, hand_name="shadow", stem="em1_shadow")
    a = App(demo_store, tmp_path, "browse", port=free_port())
    try:
        assert any("em1_shadow" in body and "'shadow'" in body for _, body in a.errors)
        assert a.scorer_names() == ["GM likelihood", "em1_lite"]
        shown = []
        client = SimpleNamespace(
            client_id=99,
            scene=a.server.scene,
            gui=a.server.gui,
            atomic=a.server.atomic,
            add_notification=lambda title, body, **kw: shown.append(body),
        )
        a._connect(client)
        assert any("shadow" in body for body in shown)
        s = a.sessions[99]  # the server keeps serving: the good checkpoint still ranks
        s.open_scene(s.panels["browse"].scene_ids[0])
        s.rerank("em1_lite")
        assert s.ranking.scorer == "em1_lite"
    finally:
        a.stop()


def test_unknown_ranker_is_an_error(tiny_app):
    with pytest.raises(DdgError, match="known: GM likelihood"):
        tiny_app.scorer("EM9")


@pytest.mark.parametrize("name", ["browse", "debug-failure", "compare-ranking", "tune"])
def test_shipped_layouts_load(name):
    assert name in available()
    assert load_layout(name).name == name


def test_rerun_blueprints_are_not_offered_as_viewer_layouts():
    assert "rerun_scene" not in available() and "browse" in available()


def test_only_loopback_counts_as_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0")


def test_record_writes_the_scene_on_screen(bundled_app, tmp_path, monkeypatch):
    monkeypatch.setattr(bundled_app, "record_dir", tmp_path / "recordings")
    s = bundled_app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    rec = s.panels["record"]
    rec.gui_path.value = "../../escape.rrd"  # the browser names a file, never a path
    assert s.guard("Record", rec.record) is None and "folder" in s.notices[-1].body
    rec.gui_path.value = "escape.rrd"
    out = rec.record()
    assert out == tmp_path / "recordings" / "escape.rrd"
    assert out.stat().st_size > 100_000


def test_the_scene_dropdown_follows_a_scene_opened_elsewhere(tiny_app):
    s = tiny_app.session_for_test()
    browse = s.panels["browse"]
    second = browse.scene_ids[1]
    assert not browse.gui_scenes.value.startswith(second)
    s.open_scene(second)  # as a grasp row, a layout or a script would
    assert browse.gui_scenes.value.split(" ")[0] == second
    assert s.bundle.scene_id == second  # and setting the dropdown did not reopen another scene


def test_two_shipped_checkpoints_add_their_logit_mean_ensemble_as_a_ranker():
    from ddg.em import SHIPPED_DIR
    from ddg.eval import ensemble_probability

    demo_data_or_skip()
    a = App(DEMO_DATA, SHIPPED_DIR, "browse", port=free_port())
    try:
        name = "em1_lite & emg (logit mean)"
        assert name in a.scorer_names() and a.is_em(name)
        assert not a.scorer(name).tunable  # GA/SA climb one EM
        assert a.default_scorer == "emg"
        s = a.session_for_test()
        s.open_scene(s.app.dataset.scenes(columns=["scene_id"]).column(0)[0].as_py())
        parts = [a.scorer(n).score(s.bundle, s.candidates) for n in ("em1_lite", "emg")]
        joint = a.scorer(name).score(s.bundle, s.candidates)
        np.testing.assert_allclose(joint, ensemble_probability(parts, "logit"))
        assert np.all((joint >= 0) & (joint <= 1)) and len(joint) == len(s.candidates)
    finally:
        a.stop()
