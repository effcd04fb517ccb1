"""Camera, view sampling, depth rendering and clouds of ddg.sensing."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ddg.errors import SensingError
from ddg.geometry import invert, transform_points
from ddg.sensing import (
    CARMINE_1_09,
    MIN_OBJECT_POINTS,
    NO_HIT,
    OBJECT_LABEL,
    TABLE_LABEL,
    DepthRenderer,
    View,
    depth_to_points,
    frame_to_cloud,
    has_enough_points,
    look_at,
    require_enough_points,
    sample_views,
    table_mesh,
    voxel_downsample,
)

BOX_H = 0.1
CAM_H = 0.8


@pytest.fixture(scope="module")
def box_renderer() -> DepthRenderer:
    box = trimesh.creation.box(extents=(0.1, 0.1, BOX_H))
    box.apply_translation((0.0, 0.0, BOX_H / 2))
    return DepthRenderer([(table_mesh(), TABLE_LABEL), (box, OBJECT_LABEL)])


@pytest.fixture(scope="module")
def top_view() -> View:
    return View(look_at((0.0, 0.0, CAM_H), (0.0, 0.0, 0.0)), CARMINE_1_09, 0)


def test_carmine_intrinsics_match_the_sensor():
    c = CARMINE_1_09
    assert (c.width, c.height) == (640, 480)
    assert math.degrees(2 * math.atan(c.width / 2 / c.fx)) == pytest.approx(57.5)
    assert math.degrees(2 * math.atan(c.height / 2 / c.fy)) == pytest.approx(45.0)
    assert (c.near, c.far) == (0.35, 1.4)


def test_look_at_is_opencv_and_right_handed():
    T = look_at((1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(T[:3, 2], (-1, 0, 0))  # z forward
    np.testing.assert_allclose(T[:3, 1], (0, 0, -1))  # y down
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    down = look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(down[:3, 2], (0, 0, -1))


def test_box_depth_is_exact_without_noise(box_renderer, top_view):
    frame = box_renderer.render(top_view, noise=False)
    assert frame.depth.dtype == np.float32 and frame.labels.dtype == np.int16
    obj = frame.labels == OBJECT_LABEL
    assert obj.sum() > 1000
    np.testing.assert_allclose(frame.depth[obj], CAM_H - BOX_H, atol=1e-5)
    np.testing.assert_allclose(frame.depth[frame.labels == TABLE_LABEL], CAM_H, atol=1e-5)
    assert frame.labels[240, 320] == OBJECT_LABEL and frame.labels[10, 10] == TABLE_LABEL


def test_box_depth_with_noise_is_within_sigma(box_renderer, top_view):
    frame = box_renderer.render(top_view, rng=0, noise=True)
    z = frame.depth[frame.labels == OBJECT_LABEL]
    z = z[z > 0]
    sigma = box_renderer.noise.sigma(CAM_H - BOX_H)
    err = z - (CAM_H - BOX_H)
    assert abs(np.mean(err)) < sigma / 4
    # Quantisation widens the spread by at most a disparity step (≈ 1.4 mm at 0.7 m).
    assert 0.5 * sigma < np.std(err) < sigma + 0.0015
    assert len(np.unique(z)) < len(z) / 20  # disparity-like quantisation: few distinct values


def test_back_projected_box_points_lie_on_its_top(box_renderer, top_view):
    frame = box_renderer.render(top_view, noise=False)
    cloud = frame_to_cloud(frame, rng=0, calib_sigma=0.0)
    assert len(cloud) == np.sum(frame.labels == OBJECT_LABEL)
    np.testing.assert_allclose(cloud.points[:, 2], BOX_H, atol=1e-5)
    assert np.all(np.abs(cloud.points[:, :2]) <= 0.05 + 1e-5)
    p_cam, pix = depth_to_points(frame.depth, CARMINE_1_09)
    assert p_cam.shape == (pix.shape[0], 3) and pix.dtype == np.int32
    np.testing.assert_allclose(p_cam[:, 2], frame.depth[pix[:, 0], pix[:, 1]])


@pytest.mark.parametrize(("angle_deg", "kept"), [(60.0, True), (83.0, False)])
def test_grazing_pixels_are_dropped(angle_deg, kept):
    wall = trimesh.creation.box(extents=(0.01, 2.0, 2.0))
    wall.apply_transform(
        trimesh.transformations.rotation_matrix(math.radians(angle_deg), (0, 0, 1))
    )
    wall.apply_translation((0.7, 0.0, 0.0))
    view = View(look_at((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)))
    renderer = DepthRenderer([(wall, 2)])
    centre = (slice(230, 250), slice(310, 330))
    assert np.all(renderer.render(view, noise=False).depth[centre] > 0)
    assert np.all((renderer.render(view, rng=0).depth[centre] > 0) == kept)


def test_out_of_range_and_missed_rays_read_zero(box_renderer):
    far = View(look_at((1.3, 0.0, 0.5), (0.0, 0.0, 0.0)))
    exact = box_renderer.render(far, noise=False)
    assert np.all((exact.depth == 0) | (exact.depth >= 0.35) & (exact.depth <= 1.4))
    assert np.any((exact.depth == 0) & (exact.labels == TABLE_LABEL))  # table beyond 1.4 m
    sky = box_renderer.render(View(look_at((0.0, 0.0, 0.5), (0.0, 0.0, 2.0))), rng=0)
    assert np.all(sky.labels == NO_HIT) and np.all(sky.depth == 0)


def test_render_and_cloud_are_bit_identical_for_a_seed(box_renderer):
    view = sample_views(3, (0, 0, 0.05), 1)[0]
    a, b = box_renderer.render(view, rng=7), box_renderer.render(view, rng=7)
    assert np.array_equal(a.depth, b.depth) and np.array_equal(a.labels, b.labels)
    c = box_renderer.render(view, rng=8)
    assert not np.array_equal(a.depth, c.depth)
    ca, cb, cc = frame_to_cloud(a, 5), frame_to_cloud(a, 5), frame_to_cloud(a, 6)
    assert np.array_equal(ca.points, cb.points) and not np.array_equal(ca.points, cc.points)


def test_calibration_offset_is_shared_by_default_and_per_point_on_request(box_renderer, top_view):
    frame = box_renderer.render(top_view, noise=False)
    exact = frame_to_cloud(frame, 0, calib_sigma=0.0).points
    shared = frame_to_cloud(frame, 0).points - exact
    np.testing.assert_allclose(shared, shared[:1].repeat(len(shared), 0), atol=1e-6)
    per_point = frame_to_cloud(frame, 0, calib_mode="per_point").points - exact
    assert np.std(per_point[:, 0]) == pytest.approx(0.004, rel=0.1)


def test_sample_views_obey_the_paper_ranges_and_aim_at_the_target():
    target = np.array([0.1, -0.2, 0.05])
    views = sample_views(0, target, 200)
    assert [v.view_id for v in views] == list(range(200))
    off = np.array([v.position for v in views]) - target
    dist = np.linalg.norm(off, axis=1)
    elev = np.degrees(np.arcsin(off[:, 2] / dist))
    azim = np.arctan2(off[:, 1], off[:, 0]) % (2 * np.pi)
    assert np.all((dist >= 0.4) & (dist <= 0.75))
    assert np.all((elev >= 30) & (elev <= 57))
    assert azim.max() - azim.min() > 5.5  # covers the circle
    for v in views[:20]:
        p_cam = transform_points(invert(v.T_world_cam), target[None])
        uv = v.intrinsics.project(p_cam)[0]
        assert np.hypot(uv[0] - 319.5, uv[1] - 239.5) < 80  # aim noise is 1 cm
    same = sample_views(0, target, 200)
    assert all(
        np.array_equal(a.T_world_cam, b.T_world_cam) for a, b in zip(views, same, strict=True)
    )


def test_min_object_points_rule():
    assert MIN_OBJECT_POINTS == 250
    assert has_enough_points(np.zeros((250, 3))) and not has_enough_points(np.zeros((249, 3)))
    with pytest.raises(SensingError, match="249 points"):
        require_enough_points(np.zeros((249, 3)))


def test_depth_to_points_rejects_wrong_shape_and_nan():
    with pytest.raises(SensingError, match=r"\(480, 640\)"):
        depth_to_points(np.zeros((480, 641), np.float32), CARMINE_1_09)
    bad = np.zeros((480, 640), np.float32)
    bad[3, 4] = np.nan
    with pytest.raises(SensingError, match="non-finite"):
        depth_to_points(bad, CARMINE_1_09)


def test_frame_to_cloud_rejects_unknown_label(box_renderer, top_view):
    frame = box_renderer.render(top_view, noise=False)
    with pytest.raises(SensingError, match="unknown label"):
        frame_to_cloud(frame, 0, labels=(7,))


def test_renderer_and_views_reject_bad_input():
    with pytest.raises(SensingError):
        DepthRenderer([])
    with pytest.raises(SensingError, match="label"):
        DepthRenderer([(table_mesh(), -3)])
    with pytest.raises(SensingError, match="rotation"):
        View(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(SensingError, match="elevation"):
        sample_views(0, (0, 0, 0), 2, elevation=(1.0, 0.5))


def test_voxel_downsample_keeps_one_point_per_voxel():
    pts = np.random.default_rng(0).uniform(0, 0.01, (1000, 3))
    idx = voxel_downsample(pts, 0.005)
    assert len(idx) == 8 and np.all(np.diff(idx) > 0)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
)
def test_look_at_puts_the_target_on_the_optical_axis(eye, target):
    eye, target = np.array(eye), np.array(target)
    assume(np.linalg.norm(target - eye) > 1e-3)
    T = look_at(eye, target)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    p_cam = transform_points(invert(T), target[None])[0]
    np.testing.assert_allclose(p_cam[:2], 0.0, atol=1e-9)
    assert p_cam[2] > 0
