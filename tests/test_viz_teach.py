"""The Teach workspace: author a grasp on a training object, test it, save it as a
demonstration, learn GM1 from it and propose on a test object (server side; the browser test
drives the same steps in a page)."""

from __future__ import annotations

import numpy as np
import pytest
from test_viz_session import demo_data_or_skip, free_port

from ddg.data import Dataset
from ddg.gm._demonstration import Demonstration
from ddg.gm.demos import demo_waypoints
from ddg.hands import load_hand
from ddg.sim import simulate
from ddg_viz import App
from ddg_viz._defaults import DEMO_DATA
from ddg_viz.panels.teach import parse_waypoint, rpy_to_wxyz, wxyz_to_rpy

TRAIN_SCENE, TEST_SCENE = "shaker_000-2", "mug_021-0"


def good_grasp(scene_id: str = TRAIN_SCENE) -> np.ndarray:
    """A grasp (7 + D) whose authored approach succeeds on ``scene_id``: the final waypoint of
    the first stored successful grasp there for which it does (what a person would type)."""
    demo_data_or_skip()
    h = load_hand("dlr2")
    with Dataset.open(DEMO_DATA) as ds:
        a = ds.scene_arrays(scene_id)
        rows = ds.grasps(f"scene_id = '{scene_id}'", columns=["outcome"], order_by="grasp_id")
        scene = None
        for i, r in enumerate(rows.to_pylist()):
            if r["outcome"] != "success":
                continue
            g = np.asarray(a["traj_world"][i][-1], np.float64)
            if scene is None:
                from ddg.scene import scene_from_id

                scene = scene_from_id(scene_id)
            if simulate(scene, demo_waypoints(h, g)).success:
                return np.round(g, 4)
    pytest.skip(f"no stored grasp of {scene_id} succeeds with the authored approach")


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    demo_data_or_skip()
    a = App(DEMO_DATA, "ddg/em/checkpoints", "browse", port=free_port(),
            record_dir=tmp_path_factory.mktemp("teach"))  # fmt: skip
    yield a
    a.stop()


def test_rpy_and_text_round_trip():
    q = rpy_to_wxyz((10.0, -20.0, 30.0))
    assert np.allclose(wxyz_to_rpy(q), (10.0, -20.0, 30.0))
    assert np.allclose(parse_waypoint("[1, 2 3,4]", 4), [1, 2, 3, 4])
    with pytest.raises(Exception, match="must be 4 finite numbers; got 3"):
        parse_waypoint("1 2 3", 4)
    with pytest.raises(Exception, match="must be 4 numbers"):
        parse_waypoint("1 2 x 4", 4)


def test_author_test_save_learn_and_propose_on_a_test_object(app):
    g = good_grasp()
    s = app.session_for_test()
    t = s.panels["teach"]
    s.open_scene(TRAIN_SCENE)
    t.start()
    assert t.grasp is not None and t.grasp[2] > s.bundle.object_mesh.bounds[1][2]
    assert "No link within" in t.gui_contacts.content  # the open hand starts clear of it
    with pytest.raises(Exception, match="test the grasp first"):
        t.save()
    t.gui_text.value = ", ".join(f"{v}" for v in g)
    t._from_text()
    assert np.allclose(t.grasp[:3], g[:3]) and "link touching" in t.gui_contacts.content
    assert "success" in t.test()
    assert not t.gui_save.disabled
    t.gui_name.value = "../evil"
    with pytest.raises(Exception, match="use 1-64 letters"):
        t.save()
    t.gui_name.value = "shaker_power"
    assert "saved" in t.save()
    t.save()  # a second save never overwrites the first
    names = sorted(p.name for p in t.demo_dir().iterdir())
    assert names == ["shaker_power-2.npz", "shaker_power.npz"]
    d = Demonstration.load(t.demo_dir() / "shaker_power.npz")
    assert d.object_id == "shaker_000" and "trial outcome: success" in d.notes
    assert "learned GM1 from 2" in t.learn()
    s.open_scene(TEST_SCENE)
    assert "proposed" in t.propose()
    c = s.candidates
    assert c.source == "taught GM1 live" and len(c) > 0
    top = int(s.top(1)[0])
    result = simulate(s.bundle.scene, c.waypoints[top])
    print(f"taught GM1's top grasp on {TEST_SCENE}: {result.outcome} ({result.cause})")


def test_a_failed_test_cannot_be_saved(app):
    s = app.session_for_test()
    t = s.panels["teach"]
    s.open_scene(TRAIN_SCENE)
    t.start()  # the open hand in the air: it grasps nothing
    assert "failure" in t.test() or "collided" in t.test()
    assert t.gui_save.disabled
    with pytest.raises(Exception, match="only a successful trial"):
        t.save()
