"""The grasp trial: outcomes and causes, validation, determinism, recording, files, workers."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from ddg.errors import ConfigError, HandError, SimError
from ddg.hands import load_hand
from ddg.sim import (
    Cause,
    ObjectRecipe,
    Outcome,
    Phase,
    TrialConfig,
    TrialRecording,
    build_model,
    load_grasps,
    power_grasp_for_cylinder,
    simulate,
    simulate_from_file,
    simulate_many,
    straight_approach,
)

RADIUS, HEIGHT, MASS = 0.033, 0.12, 0.3


def _can() -> trimesh.Trimesh:
    can = trimesh.creation.cylinder(radius=RADIUS, height=HEIGHT, sections=32)
    can.apply_translation([0.0, 0.0, HEIGHT / 2])
    return can


@pytest.fixture(scope="module")
def hand():
    return load_hand("dlr2")


@pytest.fixture(scope="module")
def can_models(hand):
    """Compiled can scenes keyed by friction (built once: compiling is the slow part)."""
    return {
        f: build_model(hand, [_can()], np.zeros(3), np.array([1.0, 0, 0, 0]), MASS, f)
        for f in (1.0, 0.05)
    }


@pytest.fixture(scope="module")
def grasp(hand):
    return power_grasp_for_cylinder(hand, np.zeros(3), RADIUS, HEIGHT)


@pytest.fixture(scope="module")
def success(can_models, grasp):
    return simulate(can_models[1.0], grasp)


def test_scripted_power_grasp_of_a_can_succeeds(success):
    assert success.outcome == Outcome.SUCCESS and success.cause is None
    dt_lift, dr_lift, dt_hold, dr_hold = success.lift_drift
    assert 0 <= dt_lift < 0.03 and 0 <= dt_hold < 0.03
    assert 0 <= dr_lift < 0.5 and 0 <= dr_hold < 0.5
    assert success.sim_time == pytest.approx(success.n_steps * 0.002)
    assert not success.pushed


def test_recording_covers_every_phase_at_about_33_hz(success, hand):
    rec = success.recording
    assert set(np.unique(rec.phase)) == {Phase.APPROACH, Phase.CLOSE, Phase.LIFT, Phase.HOLD}
    rate = 1.0 / np.median(np.diff(rec.time))
    assert 25 <= rate <= 50
    assert rec.wrist.dtype == np.float32 and rec.joints.shape == (rec.n_frames, hand.n_joints)
    # In the hold, the object is a metre up and touched by the hand.
    last = rec.contacts(-1)
    assert rec.object_pose[-1, 2] > 0.9 and len(last["force"]) > 0
    assert np.all(last["force"] >= 0) and np.all(last["link"] < len(hand.links))
    np.testing.assert_allclose(np.linalg.norm(last["normal"], axis=1), 1.0, atol=1e-5)


def test_recording_round_trips_through_arrays(success):
    rec = success.recording
    back = TrialRecording.from_arrays(rec.to_arrays())
    for k, v in rec.to_arrays().items():
        np.testing.assert_array_equal(getattr(back, k), v)
    wrist, q, obj = rec.pose_at(float(rec.time[5]))
    np.testing.assert_allclose(wrist, rec.wrist[5], atol=1e-6)
    bad = rec.to_arrays() | {"contact_force": rec.contact_force[:-1]}
    with pytest.raises(Exception, match="inconsistent shapes"):
        TrialRecording.from_arrays(bad)


def test_low_friction_can_drops_in_lift(can_models, grasp):
    r = simulate(can_models[0.05], grasp, TrialConfig(record=False))
    assert (r.outcome, r.cause) == (Outcome.FAILURE, Cause.DROPPED_IN_LIFT)
    assert np.isnan(r.lift_drift[2])  # the hold never happened


def test_opening_the_hand_at_hold_drops_the_can(can_models, grasp):
    r = simulate(can_models[1.0], grasp, TrialConfig(open_at_hold=True, record=False))
    assert (r.outcome, r.cause) == (Outcome.FAILURE, Cause.DROPPED_IN_HOLD)
    assert r.lift_drift[2] > 0.05


def test_relaxed_wrist_stops_the_push_and_the_can_is_still_held(can_models, grasp):
    """relax_wrist moves the wrist's target onto the wrist before closing: the close starts
    from where the hand is, so the grasp differs from the pushing trial's but still holds."""
    push = simulate(can_models[1.0], grasp, TrialConfig())
    relax = simulate(can_models[1.0], grasp, TrialConfig(relax_wrist=True))
    assert relax.success, relax.cause
    k_push = np.flatnonzero(push.recording.phase == 1)[0]
    k_relax = np.flatnonzero(relax.recording.phase == 1)[0]
    assert not np.allclose(push.recording.wrist[k_push + 5], relax.recording.wrist[k_relax + 5])


def test_path_through_the_table_collides_without_dynamics(can_models, grasp):
    w = grasp.copy()
    w[:, 2] = np.linspace(0.3, -0.05, len(w))  # dive through the table top
    w[:, 0] -= 0.3  # away from the can: the table alone must decide
    r = simulate(can_models[1.0], w)
    assert (r.outcome, r.cause) == (Outcome.COLLIDED, Cause.COLLIDED_TABLE)
    assert r.n_steps == 0 and r.recording is None


def test_precheck_ignores_the_object(can_models, grasp):
    w = grasp.copy()
    w[:, 0] += 0.05  # the last waypoints put the palm inside the can, clear of the table
    r = simulate(can_models[1.0], w, TrialConfig(record=False))
    assert r.outcome != Outcome.COLLIDED and r.n_steps > 0


def test_empty_grasp_far_from_the_object_has_no_contact(can_models, grasp):
    w = grasp.copy()
    w[:, 1] += 0.4
    r = simulate(can_models[1.0], w, TrialConfig(record=False))
    assert (r.outcome, r.cause) == (Outcome.FAILURE, Cause.NO_CONTACT)


def test_single_waypoint_is_a_valid_grasp(can_models, grasp):
    r = simulate(can_models[1.0], grasp[-1:], TrialConfig(record=False))
    assert r.outcome in (Outcome.SUCCESS, Outcome.FAILURE)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda w: w[:, :-1], "shape"),
        (lambda w: np.where(np.arange(w.shape[1]) == 9, np.nan, w), "non-finite"),
        (lambda w: np.where(np.arange(w.shape[1]) == 8, 3.0, w), "outside"),
    ],
    ids=["wrong_length", "nan", "joint_out_of_limits"],
)
def test_bad_grasp_vectors_raise_hand_error(can_models, grasp, mutate, match):
    with pytest.raises(HandError, match=match):
        simulate(can_models[1.0], mutate(grasp.copy()))


def test_same_scene_and_grasp_give_identical_results(can_models, grasp, success):
    again = simulate(can_models[1.0], grasp)
    assert (again.outcome, again.cause, again.n_steps) == (
        success.outcome,
        success.cause,
        success.n_steps,
    )
    assert again.lift_drift == success.lift_drift
    for k, v in success.recording.to_arrays().items():
        np.testing.assert_array_equal(again.recording.to_arrays()[k], v, err_msg=k)


def _hold_seconds(result) -> float:
    rec = result.recording
    t = rec.time[rec.phase == Phase.HOLD]
    return float(t[-1] - t[0])


def test_a_grasp_at_rest_ends_its_hold_early_with_the_same_outcome(can_models, grasp, success):
    full = simulate(can_models[1.0], grasp, TrialConfig(hold_rest_exit=False))
    assert full.outcome == success.outcome == Outcome.SUCCESS
    assert _hold_seconds(full) == pytest.approx(2.0, abs=0.05)
    cfg = TrialConfig()
    assert cfg.hold_min_duration - 0.05 <= _hold_seconds(success) < 1.9
    assert success.n_steps < full.n_steps
    # At rest at the exit: what the full hold adds is within the rest speed's creep bound.
    bound = cfg.rest_speed * (cfg.hold_duration - _hold_seconds(success))
    assert abs(full.lift_drift[2] - success.lift_drift[2]) < bound
    np.testing.assert_allclose(
        full.recording.object_pose[-1, :3], success.recording.object_pose[-1, :3], atol=bound
    )


def test_the_hold_runs_in_full_until_everything_is_at_rest(can_models, grasp):
    never = TrialConfig(rest_speed=1e-12, rest_angular_speed=1e-12)
    r = simulate(can_models[1.0], grasp, never)
    assert r.outcome == Outcome.SUCCESS and _hold_seconds(r) == pytest.approx(2.0, abs=0.05)


def test_the_precheck_leaves_the_collision_filters_as_they_were(can_models, grasp):
    m = can_models[1.0].model
    contype, conaffinity = m.geom_contype.copy(), m.geom_conaffinity.copy()
    w = grasp.copy()
    w[:, 2] = np.linspace(0.3, -0.05, len(w))
    assert simulate(can_models[1.0], w).outcome == Outcome.COLLIDED
    assert simulate(can_models[1.0], grasp, TrialConfig(record=False)).success
    np.testing.assert_array_equal(m.geom_contype, contype)
    np.testing.assert_array_equal(m.geom_conaffinity, conaffinity)


def test_the_sparse_jacobian_gives_the_dense_outcome(can_models, grasp):
    for cfg in (TrialConfig(jacobian="dense", record=False), TrialConfig(record=False)):
        r = simulate(can_models[1.0], grasp, cfg)
        assert r.outcome == Outcome.SUCCESS
    with pytest.raises(ConfigError, match="jacobian must be one of .*'fast'"):
        TrialConfig(jacobian="fast")


def test_blow_up_is_reported_as_sim_unstable(can_models, grasp):
    def inject(phase, model, data):
        if phase == "lift":
            data.qvel[0] = np.nan

    r = simulate(can_models[1.0], grasp, TrialConfig(record=False), hook=inject)
    assert (r.outcome, r.cause) == (Outcome.FAILURE, Cause.SIM_UNSTABLE)


def test_trial_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="timestep"):
        TrialConfig(timestep=0)
    with pytest.raises(ConfigError, match="control_every"):
        TrialConfig(control_every=0)


def test_simulate_rejects_unknown_targets(grasp):
    with pytest.raises(SimError, match="Scene, an ObjectRecipe or a SimModel"):
        simulate("not a scene", grasp)


def test_straight_approach_ends_at_the_grasp(hand):
    q = hand.open_config
    w = straight_approach(np.array([0.1, 0.2, 0.3]), np.array([1.0, 0, 0, 0]), q, [1, 0, 0], 0.1)
    assert w.shape == (10, hand.waypoint_dim)
    np.testing.assert_allclose(w[-1, :3], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(w[0, :3], [0.0, 0.2, 0.3])


def test_grasp_files_are_read_and_checked(tmp_path, hand, grasp):
    dim = hand.waypoint_dim
    npz = tmp_path / "g.npz"
    np.savez(npz, waypoints=np.stack([grasp, grasp]), grasp_type=np.array([1, 2]))
    w, gt = load_grasps(npz, dim)
    assert w.shape == (2, 10, dim) and gt.tolist() == [1, 2]
    js = tmp_path / "g.json"
    js.write_text(json.dumps([{"waypoints": grasp.tolist(), "grasp_type": 3}]))
    w, gt = load_grasps(js, dim)
    assert w.shape == (1, 10, dim) and gt.tolist() == [3]
    bad = tmp_path / "bad.npz"
    np.savez(bad, waypoints=np.zeros((2, 10, dim - 1)))
    with pytest.raises(HandError, match=rf"bad.npz.*expected \(N, W, {dim}\)"):
        load_grasps(bad, dim)


def test_simulate_from_file_and_workers_match_in_process(tmp_path, grasp):
    recipe = ObjectRecipe.from_parts([_can()], mass=MASS, friction=1.0)
    far = grasp.copy()
    far[:, 1] += 0.4
    path = tmp_path / "g.npz"
    np.savez(path, waypoints=np.stack([grasp, far]), grasp_type=np.array([4, 5]))
    local = simulate_from_file(recipe, path, config=TrialConfig(record=False))
    assert [r.cause for r in local] == [None, Cause.NO_CONTACT]
    assert [r.grasp_type for r in local] == [4, 5]
    pooled = simulate_many(
        [(recipe, grasp, 4), (recipe, far, 5)],
        workers=2,
        progress=False,
        config=TrialConfig(record=False),
    )
    assert [r.to_dict() | {"wall_time": 0} for r in pooled] == [
        r.to_dict() | {"wall_time": 0} for r in local
    ]
    json.dumps([r.to_dict() for r in pooled])


def test_workers_can_build_convex_parts_with_a_cold_cache(tmp_path, monkeypatch):
    """Worker processes may start CoACD's guarded child process (a daemonic Pool could not)."""
    from ddg.scene import scene_from_id
    from ddg.sim import TrialJob, simulate_many

    monkeypatch.setenv("DDG_CACHE", str(tmp_path / "cold"))
    scene = scene_from_id("can_001-0")
    far = np.concatenate([[0.0, 0.0, 0.6, 1.0, 0.0, 0.0, 0.0], load_hand("dlr2").open_config])
    jobs = [TrialJob(scene, np.stack([far, far])) for _ in range(2)]
    results = simulate_many(jobs, workers=2, progress=False)
    assert [r.cause for r in results] == ["no_contact", "no_contact"]
    assert any((tmp_path / "cold").rglob("*.npz")), "the workers filled the cold cache"


def _shell_parts() -> list[trimesh.Trimesh]:
    """A cup of 9 convex parts: a base slab and a ring of 8 wall slabs (a shell's wedges)."""
    parts = [
        trimesh.creation.box(
            [0.08, 0.08, 0.01], trimesh.transformations.translation_matrix([0, 0, 0.005])
        )
    ]
    for k in range(8):
        a = 2 * np.pi * k / 8
        wall = trimesh.creation.box([0.01, 0.035, 0.08])
        wall.apply_transform(trimesh.transformations.rotation_matrix(a, [0, 0, 1]))
        wall.apply_translation([0.045 * np.cos(a), 0.045 * np.sin(a), 0.04])
        parts.append(wall)
    return parts


def _object_contacts(sm) -> list[tuple[str, str]]:
    import mujoco

    d, m = sm.data, sm.model
    names = []
    for g in d.contact.geom[: d.ncon]:
        a, b = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(i)) for i in g)
        if "object" in a or "object" in b:
            names.append((a, b))
    return names


def test_the_object_rests_on_the_table_through_its_support_hull(hand):
    import mujoco

    parts = _shell_parts()
    pose = (np.zeros(3), np.array([1.0, 0, 0, 0]))
    hull = build_model(hand, parts, *pose, MASS, 1.0)
    each = build_model(hand, parts, *pose, MASS, 1.0, support_hull=False)
    rest = {}
    for name, sm in (("hull", hull), ("parts", each)):
        m, d = sm.model, sm.data
        mujoco.mj_resetData(m, d)
        fq = sm.ids.free_qpos_adr
        d.qpos[fq : fq + 3] = d.mocap_pos[sm.ids.mocap_id] = [0.0, 0.0, 0.6]
        for _ in range(250):  # 0.5 s of settling, the hand far above
            mujoco.mj_step(m, d)
        rest[name] = d.xpos[sm.object_body].copy()
        assert m.body_mass[sm.object_body] == pytest.approx(MASS)
        contacts = _object_contacts(sm)
        if name == "hull":
            # the footprint touches the floor plane at up to 4 points; no part touches the table
            assert contacts and all(
                set(c) == {"object/support_hull", "support_floor"} for c in contacts
            )
            assert 3 <= len(contacts) <= 4
            assert int(sm.object_geom_mask.sum()) == len(parts)  # the hull is not an object part
        else:
            assert len(contacts) >= 5 and all("table" in c for c in contacts)
    # at rest on the table top where it was put; the parts' one contact each creeps (~2 mm)
    np.testing.assert_allclose(rest["hull"], 0.0, atol=5e-4)
    np.testing.assert_allclose(rest["hull"], rest["parts"], atol=3e-3)


def test_the_support_hull_keeps_the_can_trials_outcomes(hand, grasp):
    for friction, outcome in ((1.0, Outcome.SUCCESS), (0.05, Outcome.FAILURE)):
        for support in (True, False):
            sm = build_model(
                hand,
                [_can()],
                np.zeros(3),
                np.array([1.0, 0, 0, 0]),
                MASS,
                friction,
                support_hull=support,
            )
            assert simulate(sm, grasp, TrialConfig(record=False)).outcome == outcome
