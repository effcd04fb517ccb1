"""ddg.hands sanity check in MuJoCo: the built-in hand power-grasps and lifts a can."""

from __future__ import annotations

import mujoco
import numpy as np

from ddg.geometry import matrix_to_quat
from ddg.hands import load_hand

#: Hand axes in the world for a side grasp: palm normal -X, thumb up (+Z), fingers along +Y.
R_WORLD_HAND = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


def can_scene(hand, radius=0.033, half_height=0.06, mass=0.3, friction=0.8):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.4, 0.4, 0.02], pos=[0, 0, -0.02]
    )
    can = spec.worldbody.add_body(name="can", pos=[0, 0, half_height])
    can.add_freejoint()
    can.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[radius, half_height],
        mass=mass,
        friction=[friction, 0.005, 0.0001],
    )
    handles = hand.attach(spec)
    model = spec.compile()
    return model, mujoco.MjData(model), handles.ids(model)


def test_dlr2_power_grasps_lifts_and_holds_a_can():
    hand = load_hand("dlr2")
    model, data, ids = can_scene(hand)
    quat = matrix_to_quat(R_WORLD_HAND)
    # can centre 6 mm off the palm face, 0.068 m up the palm from the wrist
    p_grasp = np.array([0, 0, 0.06]) - R_WORLD_HAND @ np.array([0.015 + 0.033 + 0.006, 0, 0.068])
    p_start = p_grasp + [0.12, 0.0, 0.0]
    ids.set_state(data, hand.waypoint(p_start, quat))
    mujoco.mj_forward(model, data)

    def run(seconds, wrist=None):
        t0 = data.time
        for _ in range(int(round(seconds / model.opt.timestep))):
            if wrist is not None:
                ids.set_wrist_target(data, wrist(data.time - t0), quat)
            mujoco.mj_step(model, data)

    can = model.body("can").id
    run(0.6, lambda t: p_start + (p_grasp - p_start) * min(1.0, t / 0.5))
    assert np.linalg.norm(ids.wrist_pose(data)[:3] - p_grasp) < 2e-3
    assert np.linalg.norm(data.xpos[can] - [0, 0, 0.06]) < 0.01  # approach did not push it
    ids.set_joint_targets(data, hand.close_target(hand.open_config))
    run(0.8)
    lift = np.array([0.0, 0.0, 0.2])
    run(1.0, lambda t: p_grasp + lift * min(1.0, t / 0.8))
    z_lifted = data.xpos[can, 2]
    run(1.0)
    assert z_lifted > 0.25
    assert abs(data.xpos[can, 2] - z_lifted) < 0.005  # held for 1 s without slipping
    wrist = ids.wrist_pose(data)[:3]
    assert np.linalg.norm(data.xpos[can] - wrist) < 0.15
