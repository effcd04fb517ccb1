"""The Teach workspace: author a grasp on a training object, test it, save it as a
demonstration, learn GM1 from it and propose on a test object (server side; the browser test
drives the same steps in a page)."""

from __future__ import annotations

import numpy as np
import pytest
from test_viz_session import demo_data_or_skip, free_port

from ddg.data import Dataset
from ddg.errors import HandError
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


SHADOW_GRASPS = (
    # Side power grasps (7 + 22 numbers) that a person types into the editor for the Shadow
    # hand; found by scripts/make_shadow_demos.py --scene power=shaker_000-2 (seed 0) and
    # --scene power_edge=shaker_000-2 --seed 3: from two sides of the shaker, fingers across it.
    ("shaker_000-2", "0.00107, 0.12189, 0.07292, -0.55169, -0.42242, 0.60884, -0.38277, "
                     + ", ".join(["0"] * 17 + ["0.9"] + ["0"] * 4)),
    ("shaker_000-2", "-0.05562, -0.07455, 0.0747, -0.19468, 0.67715, 0.19305, 0.68286, "
                     + ", ".join(["0"] * 17 + ["0.9"] + ["0"] * 4)),
)  # fmt: skip
"""(training scene, Shadow grasp as typed) whose authored approach succeeds there."""


@pytest.fixture
def shadow():
    pytest.importorskip("gymnasium_robotics", reason="the shadow extra: pip install ddg[shadow]")
    return load_hand("shadow")


def test_teach_the_shadow_hand_two_demonstrations_learn_propose_and_simulate(app, shadow):
    s = app.session_for_test()
    t = s.panels["teach"]
    assert "shadow" in app.teach_hands
    with pytest.raises(Exception, match="expected one of"):
        t.set_hand("no_such_hand")
    for k, (sid, text) in enumerate(SHADOW_GRASPS):
        s.open_scene(sid)
        t.set_hand("shadow")
        assert len(t.gui_joints) == shadow.n_joints and t.rig.hand.name == "shadow"
        assert t.demo_dir().name == "shadow"
        t.gui_text.value = text
        t._from_text()
        assert "success" in t.test(), sid
        assert s.panels["replay"].rig_hand == "shadow"
        t.gui_name.value = f"shadow_{k}"
        assert "saved" in t.save()
    assert len(list(t.demo_dir().glob("*.npz"))) == len(SHADOW_GRASPS)
    assert f"learned GM1 from {len(SHADOW_GRASPS)}" in t.learn()
    s.open_scene(TEST_SCENE)
    stored = s.candidates
    assert "shown on the shadow hand" in t.propose()
    assert s.candidates is stored  # another hand's proposals are not the store hand's candidates
    assert t.proposed is not None and t.proposal_rig.hand.name == "shadow"
    out = t.simulate_proposal()
    assert "proposal 1 on" in out and t.sim_result is not None
    print(f"Shadow taught GM1's top grasp on {TEST_SCENE}: {t.sim_result}")
    t.set_hand(app.hand_name)  # back to the store's hand: its own sliders and folder
    assert len(t.gui_joints) == load_hand(app.hand_name).n_joints and t.proposed is None


def test_a_bad_hand_spec_is_refused_when_the_app_starts(tmp_path):
    demo_data_or_skip()
    with pytest.raises(HandError, match="no spec.toml at that path"):
        App(DEMO_DATA, None, "browse", serve=False, hand_specs=[tmp_path / "nope"])


def test_teach_on_a_library_object_not_in_the_store(app):
    """The shipped power demonstration's grasp typed on the library can (can_000-0 is in no
    store here): drawn in place of the open scene's object, tested, saved with its scene."""
    from ddg.gm.demos import demonstration_path

    s = app.session_for_test()
    t = s.panels["teach"]
    s.open_scene(TRAIN_SCENE)
    t.gui_lib.value = "can_000-0"
    t.use_library()
    sub = t.subject()
    assert sub.source == "library" and sub.scene.scene_id == "can_000-0"
    assert t.obj_node is not None and not s.panels["scene"].nodes["mesh"].visible
    assert "library scene `can_000-0`" in t.gui_object.content
    g = Demonstration.load(demonstration_path("power")).waypoints[-1]
    t.set_grasp(g)
    out = t.test()
    assert t.tested["subject"] is sub and s.panels["replay"].trial_object[0] is sub
    print(f"the shipped power grasp, authored on can_000-0: {out}")
    if "success" in out:
        t.gui_name.value = "can_power"
        t.save()
        assert Demonstration.load(t.demo_dir() / "can_power.npz").object_id == "can_000"
    t.gui_lib.value = "nope_000-0"
    with pytest.raises(Exception, match="nope"):
        t.use_library()
    s.open_scene(TRAIN_SCENE)  # a scene opened from Browse: its object again
    assert t.obj is None and t.subject().source == "scene" and t.obj_node is None


def test_teach_on_an_uploaded_mesh_and_propose_on_it(app, tmp_path):
    """A cylinder uploaded as STL stands at the origin; a bad file is one error naming it; a GM
    proposes on one rendered view of it and its top proposal's trial runs on the upload."""
    import trimesh

    from ddg.gm._pretrained import default_gm1

    s = app.session_for_test()
    t = s.panels["teach"]
    s.open_scene(TRAIN_SCENE)
    with pytest.raises(Exception, match=r"'notes\.txt': expected a mesh"):
        t.use_upload("notes.txt", b"hello")
    with pytest.raises(Exception, match="uploaded file 'bad.stl'"):
        t.use_upload("bad.stl", b"not an stl")
    can = trimesh.creation.cylinder(radius=0.033, height=0.12)
    can.apply_translation([0, 0, 0.06])
    t.use_upload("../../my can.stl", can.export(file_type="stl"))
    sub = t.subject()
    assert sub.source == "upload" and (app.record_dir / "uploads" / "my_can.stl").is_file()
    assert not (tmp_path.parent / "my can.stl").exists()
    assert np.allclose(sub.mesh.bounds[:, 2], [0.0, 0.12], atol=2e-3)
    t.gm = default_gm1(app.hand_name)  # as if learned: the upload is proposed on as any object
    out = t.propose()
    assert "a rendered view" in out and t.proposed is not None and t.proposal_cloud is not None
    assert s.candidates.source != "taught GM1 live"  # an upload's proposals stay in Teach
    result = t.simulate_proposal()
    assert "proposal 1 on user_my_can-0" in result
    print(f"GM1's top proposal on the uploaded cylinder: {t.sim_result}")
