"""ddg.hands: specs, limits, waypoint checks, FK against MuJoCo, torch FK, meshes, attach."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ddg.errors import HandError
from ddg.hands import MODEL_PREFIX, fk, hand_meshes, link_meshes, load_hand
from ddg.hands._spec import builtin_hands

HAS_SHADOW = importlib.util.find_spec("gymnasium_robotics") is not None
HAS_TORCH = importlib.util.find_spec("torch") is not None
HANDS = [
    "dlr2",
    pytest.param(
        "shadow",
        marks=pytest.mark.skipif(
            not HAS_SHADOW, reason="gymnasium-robotics not installed (pip install ddg[shadow])"
        ),
    ),
]
FINGERS = ("thumb", "fore", "middle", "ring", "little")


def random_waypoints(hand, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    q = rng.uniform(hand.lower, hand.upper, size=(n, hand.n_joints))
    return np.concatenate([rng.uniform(-1, 1, (n, 3)), quat, q], axis=1)


def mujoco_poses(hand, w: np.ndarray, bodies) -> np.ndarray:
    m = hand.model
    d = mujoco.MjData(m)
    adr = [m.joint(MODEL_PREFIX + j).qposadr[0] for j in hand.joint_names]
    ids = [m.body(MODEL_PREFIX + b).id for b in bodies]
    out = np.zeros((len(w), len(ids), 4, 4))
    for n, wn in enumerate(w):
        d.qpos[:7] = wn[:7]
        d.qpos[adr] = wn[7:]
        mujoco.mj_kinematics(m, d)
        out[n, :, :3, :3] = d.xmat[ids].reshape(-1, 3, 3)
        out[n, :, :3, 3] = d.xpos[ids]
        out[n, :, 3, 3] = 1.0
    return out


def write_spec(tmp_path: Path, text_edit) -> Path:
    src = builtin_hands()["dlr2"]
    shutil.copy(src.parent / "dlr2.xml", tmp_path / "dlr2.xml")
    path = tmp_path / "spec.toml"
    path.write_text(text_edit(src.read_text()))
    return path


def test_dlr2_joint_order_and_ranges_follow_design():
    hand = load_hand("dlr2")
    assert hand.joint_names == tuple(
        f"{f}_{j}" for f in FINGERS for j in ("ABD", "IN", "OUT", "TIP")
    )
    assert hand.n_joints == 20 and hand.waypoint_dim == 27
    lo = np.tile([-0.2618, 0.0873, 0.0873, 0.0873], 5)
    hi = np.tile([0.2618, 1.5708, 1.4835, 1.4835], 5)
    np.testing.assert_array_equal(hand.lower, lo)
    np.testing.assert_array_equal(hand.upper, hi)
    assert hand.links[0] == "palm" and len(hand.links) == 16
    assert tuple(hand.finger_links) == FINGERS
    assert 1.0 <= hand.model.body_subtreemass[1] <= 2.0


def test_dlr2_phalanx_lengths_and_palm_size():
    m = load_hand("dlr2").model
    for f in FINGERS:
        assert m.body(f"{MODEL_PREFIX}{f}_middle").pos[2] == pytest.approx(0.055)
        assert m.body(f"{MODEL_PREFIX}{f}_distal").pos[2] == pytest.approx(0.025)
    np.testing.assert_allclose(2 * m.geom(f"{MODEL_PREFIX}palm").size, [0.03, 0.095, 0.1])


@pytest.mark.parametrize("name", HANDS)
def test_fk_matches_mujoco_kinematics(name):
    hand = load_hand(name)
    w = random_waypoints(hand, 64, seed=1)
    T = fk(hand, w, all_bodies=True)
    T_mj = mujoco_poses(hand, w, hand.body_names)
    np.testing.assert_allclose(T[..., :3, 3], T_mj[..., :3, 3], atol=1e-6)
    np.testing.assert_allclose(T[..., :3, :3], T_mj[..., :3, :3], atol=1e-6)
    links = fk(hand, w)
    assert links.shape == (64, len(hand.links), 4, 4)
    np.testing.assert_allclose(links, mujoco_poses(hand, w, hand.links), atol=1e-6)


def test_fk_keeps_leading_dims_and_rejects_wrong_length():
    hand = load_hand("dlr2")
    w = random_waypoints(hand, 6).reshape(2, 3, 27)
    assert fk(hand, w).shape == (2, 3, 16, 4, 4)
    with pytest.raises(HandError, match="27"):
        fk(hand, np.zeros((4, 26)))


@pytest.mark.skipif(not HAS_TORCH, reason="torch not installed (pip install ddg[ml])")
@pytest.mark.parametrize("name", HANDS)
def test_fk_torch_matches_numpy(name):
    import torch

    from ddg.hands import fk_torch

    hand = load_hand(name)
    w = random_waypoints(hand, 32, seed=2)
    T = fk(hand, w)
    np.testing.assert_allclose(fk_torch(hand, torch.tensor(w)).numpy(), T, atol=1e-12)
    T32 = fk_torch(hand, torch.tensor(w, dtype=torch.float32))
    assert T32.dtype == torch.float32
    np.testing.assert_allclose(T32.numpy(), T, atol=1e-5)


@pytest.mark.skipif(not HAS_TORCH, reason="torch not installed (pip install ddg[ml])")
def test_fk_torch_gradients_match_finite_differences():
    import torch

    from ddg.hands import fk_torch

    hand = load_hand("dlr2")
    w = torch.tensor(random_waypoints(hand, 1, seed=3), requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: fk_torch(hand, x)[..., -4:, :3, 3], (w,), eps=1e-6)


def test_validate_waypoints_accepts_all_batch_shapes_and_repairs_small_errors():
    hand = load_hand("dlr2")
    w = random_waypoints(hand, 20, seed=4)
    w[0, 3:7] *= 1.01
    w[1, 7 + 5] = hand.upper[5] + 0.01
    out = hand.validate_waypoints(w)
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:7], axis=1), 1.0)
    assert out[1, 12] == hand.upper[5]
    assert hand.validate_waypoints(w[0]).shape == (27,)
    assert hand.validate_waypoints(w.reshape(2, 10, 27)).shape == (2, 10, 27)


def test_validate_waypoints_rejects_wrong_length():
    with pytest.raises(HandError, match=r"\(\.\.\., 27\)"):
        load_hand("dlr2").validate_waypoints(np.zeros((5, 28)))


def test_validate_waypoints_rejects_nan():
    hand = load_hand("dlr2")
    w = random_waypoints(hand, 4)
    w[2, 9] = np.nan
    with pytest.raises(HandError, match=r"non-finite.*\(2, 9\)"):
        hand.validate_waypoints(w)


def test_validate_waypoints_rejects_joints_far_outside_limits():
    hand = load_hand("dlr2")
    w = random_waypoints(hand, 4)
    w[3, 7 + 6] = 2.5
    with pytest.raises(HandError, match=r"fore_OUT.*index 13.*2\.5"):
        hand.validate_waypoints(w)


def test_validate_waypoints_rejects_non_unit_quaternion():
    hand = load_hand("dlr2")
    w = random_waypoints(hand, 4)
    w[1, 3:7] = [2.0, 0.0, 0.0, 0.0]
    with pytest.raises(HandError, match="quaternion"):
        hand.validate_waypoints(w)


def test_close_target_moves_flexion_joints_and_respects_limits():
    hand = load_hand("dlr2")
    q = hand.open_config
    target = hand.close_target(q)
    assert np.all(target >= hand.lower) and np.all(target <= hand.upper)
    abd = [hand.joint_index(f"{f}_ABD") for f in FINGERS]
    np.testing.assert_array_equal(target[abd], q[abd])
    flex = [hand.joint_index(f"{f}_IN") for f in FINGERS]
    assert np.all(target[flex] > q[flex] + 1.0)


def test_apply_coupling_sets_tip_to_out():
    hand = load_hand("dlr2")
    q = hand.apply_coupling(random_waypoints(hand, 5)[:, 7:])
    for f in FINGERS:
        np.testing.assert_array_equal(
            q[:, hand.joint_index(f"{f}_TIP")], q[:, hand.joint_index(f"{f}_OUT")]
        )


def test_unknown_spec_field_lists_valid_fields(tmp_path):
    path = write_spec(tmp_path, lambda t: "colour = 'red'\n" + t)
    with pytest.raises(HandError, match=r"'colour'.*valid fields: actuators, close, coupling"):
        load_hand(path)


def test_spec_naming_a_missing_joint_names_it(tmp_path):
    path = write_spec(tmp_path, lambda t: t.replace("little_TIP", "little_NAIL"))
    with pytest.raises(HandError, match=r"'little_NAIL' not found under body 'palm'"):
        load_hand(path)


def test_spec_naming_a_missing_body_names_it(tmp_path):
    path = write_spec(tmp_path, lambda t: t.replace('"ring_distal"]', '"ring_tip"]'))
    with pytest.raises(HandError, match=r"'ring_tip' not found"):
        load_hand(path)


def test_load_hand_by_path_and_unknown_name(tmp_path):
    path = write_spec(tmp_path, lambda t: t.replace('name = "dlr2"', 'name = "mine"'))
    assert load_hand(str(path)).name == "mine"
    with pytest.raises(HandError, match="known: dlr2, shadow"):
        load_hand("dlr3")


def test_shadow_without_gymnasium_robotics_says_what_to_install(monkeypatch):
    import ddg.hands._spec as spec_mod

    monkeypatch.setattr(spec_mod.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(HandError, match=r"pip install ddg\[shadow\]"):
        spec_mod.read_spec(builtin_hands()["shadow"])


@pytest.mark.parametrize("name", HANDS)
def test_hand_meshes_are_link_meshes_posed_by_fk(name):
    hand = load_hand(name)
    w = random_waypoints(hand, 3, seed=5)
    meshes = hand_meshes(hand, w)
    assert len(meshes) == 3
    links = link_meshes(hand)
    T = fk(hand, w)
    distal = hand.links[-1]
    local = links[distal].vertices
    posed = local @ T[1, -1, :3, :3].T + T[1, -1, :3, 3]
    # every vertex of the posed distal link is a vertex of the merged mesh
    d = np.linalg.norm(meshes[1].vertices[None] - posed[:5, None], axis=-1).min(axis=1)
    assert d.max() < 1e-9
    assert all(len(links[n].faces) > 0 for n in hand.links)


def test_attached_hand_follows_its_mocap_target():
    hand = load_hand("dlr2")
    spec = mujoco.MjSpec()
    handles = hand.attach(spec, prefix="h/")
    model = spec.compile()
    data = mujoco.MjData(model)
    ids = handles.ids(model)
    assert len(ids.actuator_ids) == 20 and len(ids.link_geom_ids) == 16
    assert np.all(model.actuator_forcerange[ids.actuator_ids] == [-1.25, 1.25])
    w = hand.waypoint(pos=(0.1, 0.0, 0.3))
    ids.set_state(data, w)
    target = np.array([0.15, 0.05, 0.35])
    ids.set_wrist_target(data, target, [0.0, 0.0, 0.0, 1.0])
    for _ in range(500):
        mujoco.mj_step(model, data)
    pose = ids.wrist_pose(data)
    assert np.linalg.norm(pose[:3] - target) < 1e-3
    assert abs(abs(pose[6]) - 1.0) < 1e-3
    np.testing.assert_allclose(ids.joint_positions(data), hand.open_config, atol=0.02)


def test_a_hand_loaded_from_its_path_is_then_known_by_name(tmp_path):
    """What records only a hand's name (a demonstration, a learned GM) finds a spec-path hand
    once it was loaded; before that, the name is unknown."""
    import uuid

    name = f"hand_{uuid.uuid4().hex[:8]}"  # a name no other test of this process has loaded
    path = write_spec(tmp_path, lambda t: t.replace('name = "dlr2"', f'name = "{name}"'))
    with pytest.raises(HandError, match=f"unknown hand '{name}'"):
        load_hand(name)
    h = load_hand(path)
    assert h.name == name and load_hand(name) is h
