"""Capturing a scene's views: discarding sparse views, determinism, clouds on the object."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from ddg.capture import FIXTURE_LABEL, capture_scene, object_centre, render_view, scene_meshes
from ddg.errors import SensingError
from ddg.objects import generate
from ddg.scene import sample_scene
from ddg.sensing import MIN_OBJECT_POINTS, DepthRenderer


@pytest.fixture(scope="module")
def mug_capture():
    obj = generate("mug", 2)
    scene = sample_scene(obj, 7)
    return obj, scene, capture_scene(scene, obj)


def test_kept_views_have_enough_object_points(mug_capture):
    _, _, cap = mug_capture
    assert len(cap.views) + len(cap.discarded) == 20
    assert len(cap.views) >= 10
    assert all(len(v.cloud) >= MIN_OBJECT_POINTS for v in cap.views)


def test_views_too_sparse_are_discarded():
    obj = generate("ball", 0)
    scene = sample_scene(obj, 3)
    cap = capture_scene(scene, obj, n_views=6, min_points=10**7)
    assert cap.views == () and cap.discarded == tuple(range(6))
    with pytest.raises(SensingError, match="not a kept view"):
        cap.view(0)


def test_capture_is_bit_identical_for_a_seed(mug_capture):
    obj, scene, cap = mug_capture
    again = capture_scene(scene, obj)
    assert [v.view_id for v in again.views] == [v.view_id for v in cap.views]
    for a, b in zip(again.views, cap.views, strict=True):
        assert np.array_equal(a.frame.depth, b.frame.depth)
        assert np.array_equal(a.cloud.points, b.cloud.points)


def test_one_view_renders_alone_as_in_the_capture(mug_capture):
    obj, scene, cap = mug_capture
    v = cap.views[-1]
    alone = render_view(scene, DepthRenderer(scene_meshes(scene, obj)), v.view)
    assert np.array_equal(alone.cloud.points, v.cloud.points)


def test_cloud_lies_on_the_object_surface(mug_capture):
    obj, scene, cap = mug_capture
    placed = scene.place(obj.mesh)
    pts = cap.views[0].cloud.points
    pts = pts - cap.views[0].cloud.calib_offset.mean(axis=0)
    _, dist, _ = trimesh.proximity.closest_point(placed, pts[:: max(1, len(pts) // 400)])
    assert np.median(dist) < 0.004
    assert np.percentile(dist, 95) < 0.015


def test_stand_is_seen_but_not_in_the_object_cloud():
    obj = generate("spoon", 0)
    scene = sample_scene(obj, 0)
    cap = capture_scene(scene, obj, n_views=4)
    assert any(np.any(v.frame.labels == FIXTURE_LABEL) for v in cap.views)
    assert all(np.all(v.cloud.labels != FIXTURE_LABEL) for v in cap.views)


def test_scene_of_another_object_is_an_error(mug_capture):
    obj, scene, _ = mug_capture
    with pytest.raises(SensingError, match="not"):
        scene_meshes(scene, generate("can", 0))


def test_cameras_sit_at_the_paper_distances(mug_capture):
    obj, scene, cap = mug_capture
    centre = object_centre(scene, obj)
    for v in cap.views:
        assert 0.38 < np.linalg.norm(v.view.position - centre) < 0.77
