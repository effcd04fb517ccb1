"""The ten stored demonstrations: one per grasp type, training objects, at contact, successful."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.gm._demonstration import GRASP_TYPES, Demonstration
from ddg.gm.demos import (
    DEMO_FRICTION,
    ObjectDistance,
    demo_scene,
    demonstration_path,
    link_distances,
    load_demonstrations,
    stored_outcome,
)
from ddg.hands import load_hand
from ddg.objects import MASS_RANGES_KG
from ddg.objects._specs import spec
from ddg.scene import Scene
from ddg.sim import simulate


@pytest.fixture(scope="module")
def demos() -> list[Demonstration]:
    return load_demonstrations("dlr2")


@pytest.fixture(scope="module")
def hand():
    return load_hand("dlr2")


def test_there_is_one_demonstration_per_grasp_type_in_order(demos):
    assert [d.grasp_type_name for d in demos] == list(GRASP_TYPES)
    assert [d.grasp_type for d in demos] == list(range(len(GRASP_TYPES)))


def test_every_file_loads_from_its_path():
    for name in GRASP_TYPES:
        assert Demonstration.load(demonstration_path(name)).grasp_type_name == name


def test_unknown_grasp_type_has_no_path():
    with pytest.raises(Exception, match="unknown grasp type"):
        demonstration_path("pinchh")


def test_demonstrations_use_training_objects(demos):
    for d in demos:
        assert spec(d.object_id).split == "train", d.name


def test_scenes_have_fixed_friction_and_midpoint_mass(demos):
    for d in demos:
        scene = Scene.from_dict(d.scene)
        lo, hi = MASS_RANGES_KG[scene.cls]
        assert scene.friction == DEMO_FRICTION
        assert scene.mass == pytest.approx(0.5 * (lo + hi))
        assert scene.object_id == d.object_id


def test_clouds_are_multi_view_and_non_trivial(demos):
    for d in demos:
        assert len(d.cloud) >= 1000, d.name
        assert len(np.unique(d.view_index)) >= 3, d.name
        assert d.view_index.max() < len(d.viewpoints)


def test_trajectories_have_ten_waypoints_ending_at_the_grasp(demos, hand):
    for d in demos:
        assert d.waypoints.shape == (10, hand.waypoint_dim)
        assert np.allclose(np.linalg.norm(d.waypoints[:, 3:7], axis=1), 1.0)
        assert np.allclose(d.waypoints[0, 7:], d.pregrasp_config), d.name


def test_grasp_and_pregrasp_configs_are_within_limits(demos, hand):
    for d in demos:
        for q in (d.grasp_config, d.pregrasp_config):
            assert np.all(q >= hand.lower - 1e-9) and np.all(q <= hand.upper + 1e-9), d.name


def test_pregrasp_is_more_open_than_the_grasp(demos, hand):
    flex = np.array(["ABD" not in n for n in hand.joint_names])
    for d in demos:
        assert d.pregrasp_config[flex].sum() < d.grasp_config[flex].sum(), d.name


def test_fingers_are_at_contact_with_the_object(demos, hand):
    finger_links = [i for i, f in enumerate(hand.link_finger) if f != "palm"]
    for d in demos:
        obj, scene = demo_scene(d.grasp_type_name)
        dist = link_distances(hand, d.grasp, ObjectDistance(scene.place(obj.mesh)), finger_links)
        assert (dist < 0.01).sum() >= 2, (d.name, dist)
        assert dist.min() > -0.003, (d.name, dist)  # touching, not deep inside


def test_stored_scene_is_the_recipe_scene(demos):
    for d in demos:
        _, scene = demo_scene(d.grasp_type_name)
        assert Scene.from_dict(d.scene) == scene


def test_every_stored_outcome_is_success(demos):
    for d in demos:
        assert stored_outcome(d) == "success", d.notes


def test_every_demonstration_succeeds_when_simulated_again(demos):
    for d in demos:
        result = simulate(Scene.from_dict(d.scene), d.waypoints)
        assert result.outcome == "success", (d.name, result.cause)
