"""Scene sampling: the paper's domain randomisation, determinism, resting on the table."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.errors import SceneError
from ddg.geometry import quat_to_matrix
from ddg.objects import MASS_RANGES_KG, generate
from ddg.scene import Scene, SceneConfig, sample_scene


@pytest.fixture(scope="module")
def mug():
    return generate("mug", 3)


@pytest.fixture(scope="module")
def can():
    return generate("can", 5)


def test_same_seed_gives_identical_scene(mug):
    assert sample_scene(mug, 11) == sample_scene(mug, 11)
    assert sample_scene(mug, 11) != sample_scene(mug, 12)


def test_parameters_follow_the_paper_ranges(can):
    scenes = [sample_scene(can, s) for s in range(40)]
    lo, hi = MASS_RANGES_KG["can"]
    assert all(0.9 <= s.scale <= 1.1 for s in scenes)
    assert all(lo <= s.mass <= hi for s in scenes)
    assert all(0.5 <= s.friction <= 1.0 for s in scenes)
    # Uniform draws spread over their range rather than sitting on one value.
    assert np.ptp([s.friction for s in scenes]) > 0.3
    assert np.ptp([s.mass for s in scenes]) > 0.5 * (hi - lo)


def test_upright_classes_only_turn_about_gravity(can):
    for s in range(10):
        R = quat_to_matrix(np.asarray(sample_scene(can, s).quat_wxyz))
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-9)


def test_mugs_get_full_random_rotations(mug):
    ups = np.array(
        [quat_to_matrix(np.asarray(sample_scene(mug, s).quat_wxyz))[2, 2] for s in range(30)]
    )
    assert np.any(ups < 0.5), "some mugs should rest on their side or upside down"


@pytest.mark.parametrize("cls", ["mug", "can", "spoon"])
def test_object_rests_on_the_table(cls):
    obj = generate(cls, 1)
    for seed in range(5):
        sc = sample_scene(obj, seed)
        lowest = sc.place(obj.mesh if obj.fixture is None else obj.fixture).bounds[0, 2]
        assert abs(lowest) < 1e-9
        centre = sc.place(obj.mesh).bounds.mean(axis=0)
        assert np.all(np.abs(centre[:2]) < 0.1)


def test_scale_stays_within_the_hand_aperture(can):
    narrow = float(min(can.mesh.extents[:2]))
    scales = [
        sample_scene(can, s, SceneConfig(hand_aperture=0.95 * narrow)).scale for s in range(20)
    ]
    assert all(0.9 <= x <= 0.95 + 1e-12 for x in scales)
    # Never below the paper's lower bound, even for an object wider than the aperture.
    assert sample_scene(can, 0, SceneConfig(hand_aperture=0.5 * narrow)).scale == 0.9


def test_scene_dict_round_trip(mug):
    sc = sample_scene(mug, 4)
    assert Scene.from_dict(sc.to_dict()) == sc


def test_scene_dict_with_unknown_key_is_an_error(mug):
    d = sample_scene(mug, 4).to_dict() | {"colour": "red"}
    with pytest.raises(SceneError, match="colour"):
        Scene.from_dict(d)


def test_object_without_mass_range_needs_one(mug):
    import dataclasses

    user = dataclasses.replace(mug, cls="user", object_id="user_x")
    with pytest.raises(SceneError, match="mass_range"):
        sample_scene(user, 0)
    sc = sample_scene(user, 0, SceneConfig(mass_range=(0.2, 0.2)))
    assert sc.mass == 0.2


@pytest.mark.parametrize(
    "kwargs",
    [
        {"scale_range": (1.2, 1.0)},
        {"friction_range": (0, 1)},
        {"hand_aperture": -1.0},
        {"mass_range": (0.3, 0.1)},
    ],
)
def test_bad_config_is_an_error(kwargs):
    with pytest.raises(SceneError):
        SceneConfig(**kwargs)


def test_negative_seed_is_an_error(mug):
    with pytest.raises(SceneError, match="seed"):
        sample_scene(mug, -1)
