"""The dlr2's opposable thumb: a scripted thumb-forefinger pinch lifts spoons by the handle."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.gm.demos import controlled_scene
from ddg.hands import fk, load_hand
from ddg.objects import make_object
from ddg.scene import sample_scene
from ddg.sim import Phase, pinch_config, pinch_grasp_for_plate, simulate

#: Pinch this far below the handle's rounded top, m.
BELOW_TOP = 0.014


@pytest.fixture(scope="module")
def hand():
    return load_hand("dlr2")


def handle_grip(obj, scene):
    """(world grip point (3,), plate normal (3,), up (3,), thickness m) of a standing
    utensil's handle, from the mesh's cross-section ``BELOW_TOP`` under its top."""
    top = float(obj.mesh.bounds[1, 2])
    section = obj.mesh.section(
        plane_origin=[0.0, 0.0, top - BELOW_TOP / scene.scale], plane_normal=[0.0, 0.0, 1.0]
    ).vertices
    lo, hi = section.min(0), section.max(0)
    T = scene.T_world_object
    grip = T[:3, :3] @ (scene.scale * 0.5 * (lo + hi)) + T[:3, 3]
    return grip, T[:3, 1], T[:3, 2], scene.scale * float(hi[1] - lo[1])


def contact_fingers(hand, result, phase=Phase.HOLD) -> set[str]:
    """Fingers touching the object in every recorded frame of ``phase``."""
    rec = result.recording
    frames = np.flatnonzero(rec.phase == int(phase))
    assert len(frames) > 0
    per_frame = [{hand.link_finger[int(i)] for i in rec.contacts(int(f))["link"]} for f in frames]
    return set.intersection(*per_frame)


def test_pinch_config_puts_thumb_and_forefinger_pads_a_plate_apart_in_front_of_the_palm(hand):
    for thickness in (0.0025, 0.004):
        q, contact, normal, along = pinch_config(hand, thickness)
        T = fk(hand, np.r_[np.zeros(3), 1.0, 0.0, 0.0, 0.0, q])
        tips = {f: T[hand.links.index(f + "_distal"), :3, 3] for f in ("thumb", "fore")}
        assert 0.05 <= contact[0] <= 0.1  # in front of the palm face (x = 0.015)
        assert abs(normal @ along) < 1e-9 and normal[2] < -0.9  # fore pad faces the wrist
        assert np.linalg.norm(tips["thumb"] - tips["fore"]) < 0.05
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper)


@pytest.mark.parametrize("object_id", ["spoon_001", "spoon_003", "spoon_005", "spoon_006"])
def test_thumb_forefinger_pinch_lifts_a_spoon_by_its_handle(hand, object_id):
    obj, scene = controlled_scene(object_id, 0)
    grip, normal, up, thickness = handle_grip(obj, scene)
    assert 0.0025 <= thickness <= 0.0042
    result = simulate(scene, pinch_grasp_for_plate(hand, grip, normal, up, thickness))
    assert result.outcome == "success", result.cause
    assert {"thumb", "fore"} <= contact_fingers(hand, result)


def test_pinch_holds_a_spoon_at_sampled_friction(hand):
    obj = make_object("spoon_004")
    scene = sample_scene(obj, 1)
    grip, normal, up, thickness = handle_grip(obj, scene)
    result = simulate(scene, pinch_grasp_for_plate(hand, grip, normal, up, thickness))
    assert result.outcome == "success", (scene.friction, result.cause)
    assert {"thumb", "fore"} <= contact_fingers(hand, result)


def test_the_same_pinch_with_the_thumb_kept_open_fails(hand):
    obj, scene = controlled_scene("spoon_003", 0)
    grip, normal, up, thickness = handle_grip(obj, scene)
    w = pinch_grasp_for_plate(hand, grip, normal, up, thickness, thumb_open=True)
    result = simulate(scene, w)
    assert result.outcome != "success"
