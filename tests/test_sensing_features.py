"""Surface features (normals, principal curvatures and directions, frames) of ddg.sensing."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.errors import SensingError
from ddg.geometry import quat_to_matrix
from ddg.sensing import estimate_features

R_CYL = 0.03
R_SPH = 0.04


def cylinder_points(noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """Front half (x > 0) of a z-axis cylinder of radius 3 cm, ~1 mm spacing, metres."""
    th, z = np.meshgrid(np.linspace(-np.pi / 2, np.pi / 2, 95), np.linspace(-0.05, 0.05, 100))
    p = np.stack([R_CYL * np.cos(th), R_CYL * np.sin(th), z], axis=-1).reshape(-1, 3)
    return p + np.random.default_rng(seed).normal(0, noise, p.shape)


def sphere_points(noise: float = 0.0) -> np.ndarray:
    """Hemisphere (x > 0) of radius 4 cm, Fibonacci lattice, ~1 mm spacing."""
    n = 20000
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5**0.5) * i
    p = R_SPH * np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)
    p = p[p[:, 0] > 0]
    return p + np.random.default_rng(1).normal(0, noise, p.shape)


def interior(p: np.ndarray, margin: float = 0.02) -> np.ndarray:
    """Points far from the sampled patch's border (a ball there is cut in half)."""
    return (p[:, 0] > margin) & (np.abs(p[:, 2]) < 0.05 - margin)


@pytest.mark.parametrize("noise", [0.0, 0.0003])
def test_cylinder_curvatures_are_one_over_r_and_zero(noise):
    p = cylinder_points(noise)
    f = estimate_features(p, viewpoint=(1.0, 0.0, 0.0))
    m = interior(p) & f.valid
    assert m.sum() > 1000
    assert np.median(f.k1[m]) == pytest.approx(1 / R_CYL, rel=0.1)
    assert abs(np.median(f.k2[m])) < 0.1 / R_CYL
    assert np.all(f.k1[f.valid] >= f.k2[f.valid])


def test_cylinder_principal_directions_are_tangential_and_axial():
    p = cylinder_points()
    f = estimate_features(p, viewpoint=(1.0, 0.0, 0.0))
    m = interior(p) & f.valid
    axis = np.array([0.0, 0.0, 1.0])
    assert np.median(np.abs(f.d1[m] @ axis)) < 0.05  # k1 direction goes around
    assert np.median(np.abs(f.d2[m] @ axis)) > 0.99  # k2 direction runs along the axis
    radial = p[m] * np.array([1, 1, 0]) / R_CYL
    assert np.median(np.sum(f.normals[m] * radial, axis=1)) > 0.999  # outward, to the camera


def test_sphere_curvatures_are_both_one_over_r():
    p = sphere_points(noise=0.0002)
    f = estimate_features(p, viewpoint=(1.0, 0.0, 0.0))
    m = (p[:, 0] > 0.02) & f.valid
    assert np.median(f.k1[m]) == pytest.approx(1 / R_SPH, rel=0.1)
    assert np.median(f.k2[m]) == pytest.approx(1 / R_SPH, rel=0.1)
    # Seen from inside (camera at the centre) the same surface is concave: negative.
    inside = estimate_features(p, viewpoint=(0.0, 0.0, 0.0))
    assert np.median(inside.k1[m]) == pytest.approx(-1 / R_SPH, rel=0.1)


def test_plane_is_flat_and_its_normals_face_the_viewpoint():
    rng = np.random.default_rng(2)
    n = np.array([0.2, -0.3, 1.0])
    n /= np.linalg.norm(n)
    u = np.cross(n, (1.0, 0.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    ab = rng.uniform(-0.05, 0.05, (4000, 2))
    p = ab[:, :1] * u + ab[:, 1:] * v + rng.normal(0, 0.0001, (4000, 1)) * n
    for viewpoint, sign in (((0, 0, 1.0), 1.0), ((0, 0, -1.0), -1.0)):
        f = estimate_features(p, viewpoint=viewpoint)
        k = np.abs(np.concatenate([f.k1[f.valid], f.k2[f.valid]]))
        assert np.median(k) < 1.0 and np.percentile(k, 99) < 3.0  # 1/m; border balls are halved
        np.testing.assert_allclose(f.normals[f.valid] @ n, sign, atol=0.01)


def test_orientation_is_the_right_handed_frame_d1_d2_n():
    p = cylinder_points(0.0002)
    f = estimate_features(p, viewpoint=(1.0, 0.0, 0.0)).compact()
    R = quat_to_matrix(f.q_wxyz.astype(np.float64))
    np.testing.assert_allclose(R[:, :, 0], f.d1, atol=1e-4)
    np.testing.assert_allclose(R[:, :, 1], f.d2, atol=1e-4)
    np.testing.assert_allclose(R[:, :, 2], f.normals, atol=1e-4)
    np.testing.assert_allclose(np.cross(f.d1, f.d2), f.normals, atol=1e-4)


def test_isolated_points_are_flagged_invalid_with_nan():
    p = np.vstack([cylinder_points(), [[1.0, 1.0, 1.0]]])
    f = estimate_features(p, viewpoint=(1.0, 0.0, 0.0))
    assert not f.valid[-1] and f.n_neighbors[-1] <= 1
    assert np.isnan(f.k1[-1]) and np.all(np.isnan(f.q_wxyz[-1])) and np.all(np.isnan(f.normals[-1]))
    assert len(f.compact()) == f.valid.sum()


def test_features_are_deterministic_and_query_voxel_subsamples():
    p = cylinder_points(0.0003, seed=4)
    a, b = estimate_features(p), estimate_features(p)
    for name in ("normals", "k1", "k2", "d1", "q_wxyz"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True)
    c = estimate_features(cylinder_points(0.0003, seed=5))
    assert not np.array_equal(a.k1, c.k1, equal_nan=True)
    s = estimate_features(p, query_voxel=0.003)
    assert len(s) < len(p) / 4
    np.testing.assert_array_equal(s.points, p[s.index].astype(np.float32))


def test_bad_clouds_raise_sensing_error():
    with pytest.raises(SensingError, match="empty"):
        estimate_features(np.zeros((0, 3)))
    with pytest.raises(SensingError, match=r"\(N, 3\)"):
        estimate_features(np.zeros((10, 2)))
    with pytest.raises(SensingError, match="at least"):
        estimate_features(cylinder_points()[:5])
    bad = cylinder_points()
    bad[7, 1] = np.nan
    with pytest.raises(SensingError, match="non-finite"):
        estimate_features(bad)
    with pytest.raises(SensingError, match="viewpoint"):
        estimate_features(cylinder_points(), viewpoint=(0.0, 1.0))
