"""Teaching the system a grasp of one's own from the command line (issue #17): `ddg demo-record`
keeps a demonstration only after its trial succeeds, `ddg learn-gm` learns GM1 or GM2 from a
folder of demonstrations, and `ddg propose --gm FILE` proposes with it on an unseen object."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from ddg.cli import main
from ddg.gm import GRASP_TYPES
from ddg.gm._demonstration import Demonstration
from ddg.gm._learn import learn_gm, load_demo_dir, load_gm
from ddg.gm.demos import demonstration_path
from ddg.sim import OUTCOMES, simulate


def _waypoints_file(tmp_path, grasp_type: str):
    demo = Demonstration.load(demonstration_path(grasp_type))
    path = tmp_path / f"{grasp_type}_waypoints.npz"
    np.savez(path, waypoints=demo.waypoints[None])
    return demo, path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A demonstration recorded through the CLI: the shipped power grasp's waypoints on the
    library scene of its can (the library's friction and mass, not the demonstration's)."""
    tmp = tmp_path_factory.mktemp("demo")
    demo, wp = _waypoints_file(tmp, "power")
    out = tmp / "demos" / "my_power.npz"
    argv = ["demo-record", "--scene", "can_000-0", "--waypoints", str(wp), "--grasp-type",
            "power", "--out", str(out), "--name", "my power"]  # fmt: skip
    assert main(argv) == 0
    return out, demo


def test_a_successful_trial_is_saved_as_a_demonstration(recorded):
    out, shipped = recorded
    d = Demonstration.load(out)
    assert d.name == "my power" and d.hand == "dlr2" and d.grasp_type_name == "power"
    assert d.object_id == "can_000" and d.scene["scene_id"] == "can_000-0"
    assert np.array_equal(d.waypoints[:-1], shipped.waypoints[:-1])  # the approach as given
    # the demonstrated grasp is the hand as it held the can: near the given wrist, fingers on it
    assert np.linalg.norm(d.waypoints[-1, :3] - shipped.waypoints[-1, :3]) < 0.02
    assert not np.array_equal(d.waypoints[-1, 7:], shipped.waypoints[-1, 7:])
    assert np.array_equal(d.pregrasp_config, shipped.waypoints[0, 7:])
    assert len(d.cloud) > 500 and len(d.viewpoints) >= 3
    assert "trial outcome: success" in d.notes


def test_a_failed_trial_is_refused_and_nothing_is_written(tmp_path, capsys):
    _, wp = _waypoints_file(tmp_path, "pinch")  # on the library teacup it makes no contact
    out = tmp_path / "pinch.npz"
    argv = ["demo-record", "--scene", "teacup_001-0", "--waypoints", str(wp), "--grasp-type",
            "pinch", "--out", str(out)]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "ended in failure (cause no_contact)" in err and "only a successful" in err
    assert not out.exists()


def test_bad_input_is_one_clear_error(tmp_path, capsys):
    _, wp = _waypoints_file(tmp_path, "power")
    base = ["demo-record", "--scene", "can_000-0", "--waypoints", str(wp), "--out",
            str(tmp_path / "x.npz")]  # fmt: skip
    assert main([*base, "--grasp-type", "grip"]) == 2
    assert "unknown grasp type 'grip'" in capsys.readouterr().err
    assert main(["learn-gm", "--demos", str(tmp_path / "none"), "--out", "gm.npz"]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["learn-gm", "--demos", str(tmp_path / "empty"), "--out", "g.npz"]) == 2
    assert "holds no demonstration files" in capsys.readouterr().err
    assert main(["learn-gm", "--demos", str(tmp_path), "--out", "g.npz"]) == 2  # not a demo
    assert "power_waypoints.npz: missing arrays" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.fixture(scope="module")
def folder(recorded, tmp_path_factory):
    """The recorded demonstration beside two shipped ones (handle, tripod)."""
    out, _ = recorded
    d = tmp_path_factory.mktemp("folder")
    shutil.copy(out, d / out.name)
    for t in ("handle", "tripod"):
        shutil.copy(demonstration_path(t), d / f"{t}.npz")
    return d


def test_learn_gm_then_propose_with_it_on_an_unseen_object(folder, tmp_path, capsys):
    gm_path = tmp_path / "my_gm1.npz"
    assert main(["learn-gm", "--demos", str(folder), "--out", str(gm_path), "--json"]) == 0
    facts = json.loads(capsys.readouterr().out)
    assert facts["gm"] == "gm1" and len(facts["demonstrations"]) == 3
    gm = load_gm(gm_path)
    assert type(gm).__name__ == "GM1" and len(gm.models) == 3
    props = tmp_path / "props.npz"
    argv = ["propose", "--scene", "mug_021-0", "--gm", str(gm_path), "--out", str(props),
            "--json"]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["proposals"]
    assert rows and {r["grasp_type"] for r in rows} <= {"power", "handle", "tripod"}
    from ddg.gm import Proposals
    from ddg.scene import scene_from_id

    p = Proposals.load(props)
    top = int(p.best(1)[0])
    result = simulate(scene_from_id("mug_021-0"), p.waypoints[top])
    assert result.outcome in OUTCOMES
    print(f"top grasp of the learned GM1 on mug_021-0: {result.outcome} ({result.cause})")


def test_learn_gm2_and_a_hand_mismatch(folder, tmp_path, capsys):
    gm2 = learn_gm(load_demo_dir(folder), "gm2")
    gm2.save(tmp_path / "gm2.npz")
    assert type(load_gm(tmp_path / "gm2.npz")).__name__ == "GM2"
    assert main(["learn-gm", "--demos", str(folder), "--hand", "shadow", "--out",
                 str(tmp_path / "s.npz")]) == 2  # fmt: skip
    assert "not for hand 'shadow'" in capsys.readouterr().err
    assert GRASP_TYPES.index("power") in set(int(m.grasp_type) for m in gm2.models)


def test_contact_grasp_carries_the_wrist_back_to_the_objects_start():
    """The object slid 2 cm along x while the fingers closed: the held grasp, in the object's
    start frame, is the wrist 2 cm back; the joints are those at the end of closing."""
    from types import SimpleNamespace

    from ddg.gm.demos._record import contact_grasp

    eye = [1.0, 0.0, 0.0, 0.0]
    rec = SimpleNamespace(
        phase=np.array([0, 1, 1, 2]),
        object_pose=np.array([[0, 0, 0.05, *eye], [0, 0, 0.05, *eye], [0.02, 0, 0.05, *eye],
                              [0.02, 0, 0.2, *eye]]),
        wrist=np.array([[0.1, 0, 0.1, *eye]] * 4),
        joints=np.array([[0.0, 0.0], [0.1, 0.2], [0.3, 0.4], [0.3, 0.4]]),
    )  # fmt: skip
    g = contact_grasp(rec, np.zeros(9))
    assert np.allclose(g[:3], [0.08, 0, 0.1]) and np.allclose(g[3:7], eye)
    assert np.allclose(g[7:], [0.3, 0.4])
    assert np.array_equal(contact_grasp(None, np.ones(9)), np.ones(9))


def test_a_hand_given_by_its_spec_path_records_learns_and_proposes(tmp_path, capsys):
    """docs/new_hand.md's path for any MJCF hand, on the command line: a spec.toml of one's own
    (here the built-in hand's MJCF under another name) is named by its path in demo-record,
    learn-gm and propose."""
    from ddg.hands import builtin_hands

    src = builtin_hands()["dlr2"]
    hand_dir = tmp_path / "myhand"
    hand_dir.mkdir()
    shutil.copy(src.parent / "dlr2.xml", hand_dir / "dlr2.xml")
    spec = hand_dir / "spec.toml"
    spec.write_text(src.read_text().replace('name = "dlr2"', 'name = "myhand"'))
    _, wp = _waypoints_file(tmp_path, "power")
    demo = tmp_path / "demos" / "power.npz"
    assert main(["demo-record", "--scene", "can_000-0", "--hand", str(spec), "--waypoints",
                 str(wp), "--grasp-type", "power", "--out", str(demo)]) == 0  # fmt: skip
    assert Demonstration.load(demo).hand == "myhand"
    gm = tmp_path / "myhand_gm1.npz"
    argv = ["learn-gm", "--demos", str(demo.parent), "--hand", str(hand_dir), "--out", str(gm)]
    assert main(argv) == 0
    capsys.readouterr()
    argv = ["propose", "--scene", "mug_021-0", "--hand", str(spec), "--gm", str(gm),
            "--out", str(tmp_path / "p.npz"), "--json"]  # fmt: skip
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["proposals"]
    assert main(["propose", "--scene", "mug_021-0", "--hand", "dlr2", "--gm", str(gm),
                 "--out", str(tmp_path / "q.npz")]) == 2  # fmt: skip
    assert "learned for hand 'myhand'" in capsys.readouterr().err
