"""Server-side tests of the viser app: sessions, panels and bad input, without a browser."""

from __future__ import annotations

import json
import shutil
import socket
import time

import numpy as np
import pytest

from ddg.errors import DdgError
from ddg_viz import App, load_layout
from ddg_viz._layout import available
from ddg_viz._scorers import Scorer
from ddg_viz.app import is_loopback


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def target_em() -> Scorer:
    """A smooth stand-in EM for tests: success probability falls with the final wrist's
    distance from a point 5 cm above the table centre."""

    def score(bundle, cands):
        d = np.linalg.norm(cands.waypoints[:, -1, :3] - [0.0, 0.0, 0.05], axis=1)
        return 1.0 / (1.0 + np.exp(20.0 * (d - 0.08)))

    return Scorer("test EM", score)


@pytest.fixture(scope="session")
def demo_store(tmp_path_factory):
    from ddg_viz._demo_store import build_demo_store

    root = tmp_path_factory.mktemp("viz") / "store"
    build_demo_store(root, n_scenes=2, n_grasps=8, n_views=2)
    return root


@pytest.fixture(scope="module")
def app(demo_store):
    a = App(demo_store, None, "browse", port=free_port(), scorers=[target_em()])
    yield a
    a.stop()


def test_open_scene_creates_layers(app):
    s = app.session_for_test()
    sid = s.panels["browse"].scene_ids[0]
    s.open_scene(sid)
    assert s.bundle.scene_id == sid
    scene = s.panels["scene"]
    assert "cloud" in scene.nodes and any(k.startswith("frustums/") for k in scene.nodes)
    assert not scene.nodes["mesh"].visible  # the robot sees only the cloud
    assert len(s.panels["gm"].hands) == min(s.layout.top_k, len(s.candidates))
    assert len(s.bundle.cloud(s.view_id)) > 100


def test_select_grasp_loads_replay_and_plays(app):
    s = app.session_for_test()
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


def test_rerank_with_em_changes_order(app):
    s = app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[0])
    s.rerank("test EM")
    assert s.ranking.scorer == "test EM"
    assert s.candidate_facts(0)["em_score"] is not None
    assert np.isfinite(s.panels["rank"].curves["optimal"][0])


def test_tune_ga1_raises_em_score(app):
    s = app.session_for_test()
    s.open_scene(s.panels["browse"].scene_ids[1])
    s.rerank("test EM")
    its = s.panels["tune"].run(animate_s=0.0)
    assert len(its) == 51 and its[-1][1] >= its[0][1]
    assert "tune GA1" in s.events


def test_two_sessions_keep_independent_selections(app):
    a, b = app.session_for_test(), app.session_for_test()
    ids = a.panels["browse"].scene_ids
    a.open_scene(ids[0])
    b.open_scene(ids[1])
    a.select_candidate(1)
    assert a.bundle.scene_id != b.bundle.scene_id
    assert a.selected == 1 and b.selected is None


def test_browse_filter_counts_and_escapes_quotes(app):
    s = app.session_for_test()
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


def test_checkpoint_for_another_hand_is_a_notification(demo_store, tmp_path):
    import torch

    torch.save({"hand": "shadow", "state_dict": {}}, tmp_path / "em_shadow.pt")
    a = App(demo_store, tmp_path, "browse", port=free_port())
    try:
        s = a.session_for_test()
        a._connect(
            type(
                "C",
                (),
                {
                    "client_id": 99,
                    "add_notification": lambda *a, **k: None,
                    "scene": a.server.scene,
                    "gui": a.server.gui,
                    "atomic": a.server.atomic,
                },
            )()
        )
        assert any("shadow" in body for _, body in a.errors)
        assert a.scorer_names() == ["GM likelihood"]
        assert s.app is a
    finally:
        a.stop()


def test_unknown_ranker_is_an_error(app):
    with pytest.raises(DdgError, match="known: GM likelihood"):
        app.scorer("EM9")


@pytest.mark.parametrize("name", ["browse", "debug-failure", "compare-ranking", "tune"])
def test_shipped_layouts_load(name):
    assert name in available()
    assert load_layout(name).name == name


def test_only_loopback_counts_as_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0")
