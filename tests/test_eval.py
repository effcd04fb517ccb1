"""GM quality evaluation: scene selection, the random baseline, and an end-to-end mini run."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.errors import ConfigError
from ddg.eval import GMQualityConfig, evaluation_scene_ids, gm_quality, random_baseline
from ddg.geometry import quat_to_matrix
from ddg.gm import GM1, learn_grasp_model
from ddg.gm._synthetic import synthetic_can_demonstration
from ddg.objects import library_specs


@pytest.fixture(scope="module")
def can_gm():
    demo, capture = synthetic_can_demonstration(0)
    return GM1([learn_grasp_model(demo)]), capture


def test_evaluation_scenes_are_novel_test_objects():
    ids = evaluation_scene_ids(50)
    test_ids = {s.object_id for s in library_specs() if s.split == "test"}
    assert len(set(ids)) == 50
    assert all(i.rpartition("-")[0] in test_ids for i in ids)
    assert evaluation_scene_ids(50) == ids


def test_baseline_faces_the_palm_at_the_cloud(can_gm):
    gm, capture = can_gm
    v = capture.views[0]
    traj = random_baseline(gm, v.cloud.points, v.view.position, np.zeros(20, int), 0)
    assert traj.shape == (20, 10, gm.hand.waypoint_dim)
    grasp = traj[:, -1]
    normal = quat_to_matrix(grasp[:, 3:7]) @ gm.hand.palm_normal
    centre = v.cloud.points.mean(axis=0)
    # The palm looks roughly towards the object and stays near it.
    towards = ((centre - grasp[:, :3]) * normal).sum(axis=1)
    assert np.mean(towards > 0) > 0.8
    assert np.all(np.linalg.norm(grasp[:, :3] - centre, axis=1) < 0.3)
    np.testing.assert_array_equal(
        grasp[:, 7:], np.broadcast_to(gm.models[0].config.grasp, (20, 20))
    )


def test_mini_evaluation_reports_rates_and_p_values(can_gm):
    gm, _ = can_gm
    report = gm_quality(GMQualityConfig(n_scenes=2, per_type=2, workers=1), gm=gm, progress=False)
    s = report.summary
    assert s["scenes"] == 2
    assert s["gm_top"]["trials"] == 2 and s["gm_all"]["trials"] == s["baseline_all"]["trials"]
    assert 0.0 <= s["top_p_value"] <= 1.0 and 0.0 <= s["all_p_value"] <= 1.0
    assert sum(s["causes_gm"].values()) == s["gm_all"]["trials"]


def test_bad_config_is_an_error():
    with pytest.raises(ConfigError, match="n_scenes"):
        GMQualityConfig(n_scenes=0)
