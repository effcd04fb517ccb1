"""Laws of ddg.geometry: pose algebra (hypothesis), kernel normalisation, sampler distributions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import integrate, stats
from scipy.special import iv

from ddg.errors import ConfigError, DdgError
from ddg.geometry import (
    antipodal_vmf_logpdf,
    gaussian_logpdf,
    invert,
    kde_logpdf,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_angle,
    quat_canonical,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
    random_quaternions,
    sample_antipodal_vmf,
    sample_vmf,
    se3_kernel_logpdf,
    transform_points,
    vmf_logpdf,
)

_floats = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quaternions = (
    hnp.arrays(np.float64, 4, elements=_floats)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
positions = hnp.arrays(np.float64, 3, elements=st.floats(-5.0, 5.0, allow_nan=False))
point_sets = hnp.arrays(np.float64, (5, 3), elements=st.floats(-5.0, 5.0, allow_nan=False))
fast = settings(max_examples=60, deadline=None)


def _same_rotation(q1, q2, atol=1e-9):
    return np.allclose(q1, q2, atol=atol) or np.allclose(q1, -q2, atol=atol)


# --- poses and quaternions -----------------------------------------------------------------------


@fast
@given(quaternions)
def test_quaternion_matrix_round_trip(q):
    R = quat_to_matrix(q)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    q2 = matrix_to_quat(R)
    assert _same_rotation(q, q2)
    assert q2[0] >= 0.0


@fast
@given(quaternions)
def test_negated_quaternion_gives_same_matrix(q):
    assert np.allclose(quat_to_matrix(q), quat_to_matrix(-q), atol=1e-14)


@fast
@given(positions, quaternions)
def test_pose_matrix_round_trip(p, q):
    p2, q2 = matrix_to_pose(pose_to_matrix(p, q))
    assert np.allclose(p, p2, atol=1e-12)
    assert _same_rotation(q, q2)


@fast
@given(positions, quaternions, positions, quaternions)
def test_invert_composed_with_transform_is_identity(p1, q1, p2, q2):
    T = pose_to_matrix(p1, q1) @ pose_to_matrix(p2, q2)
    assert np.allclose(invert(T) @ T, np.eye(4), atol=1e-10)
    assert np.allclose(T @ invert(T), np.eye(4), atol=1e-10)


@fast
@given(positions, quaternions, positions, quaternions)
def test_pose_composition_matches_quaternion_algebra(p1, q1, p2, q2):
    T = pose_to_matrix(p1, q1) @ pose_to_matrix(p2, q2)
    expected = pose_to_matrix(p1 + quat_rotate(q1, p2), quat_multiply(q1, q2))
    assert np.allclose(T, expected, atol=1e-10)


@fast
@given(positions, quaternions, point_sets)
def test_transform_points_consistent_with_matrices(p, q, pts):
    T = pose_to_matrix(p, q)
    homog = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ T.T
    out = transform_points(T, pts)
    assert out.shape == pts.shape
    assert np.allclose(out, homog[:, :3], atol=1e-10)
    assert np.allclose(out, quat_rotate(q, pts) + p, atol=1e-10)


@fast
@given(quaternions, quaternions)
def test_quat_multiply_matches_matrix_product(q1, q2):
    R12 = quat_to_matrix(quat_multiply(q1, q2))
    assert np.allclose(R12, quat_to_matrix(q1) @ quat_to_matrix(q2), atol=1e-12)


@fast
@given(quaternions, positions)
def test_quat_rotate_and_conjugate_match_matrices(q, v):
    assert np.allclose(quat_rotate(q, v), quat_to_matrix(q) @ v, atol=1e-10)
    assert np.allclose(quat_rotate(quat_conjugate(q), quat_rotate(q, v)), v, atol=1e-10)


@fast
@given(quaternions, quaternions, st.floats(0.0, 1.0))
def test_slerp_endpoints_unit_norm_and_constant_speed(q0, q1, t):
    assert _same_rotation(quat_slerp(q0, q1, 0.0), q0)
    assert _same_rotation(quat_slerp(q0, q1, 1.0), q1)
    qt = quat_slerp(q0, q1, t)
    assert np.isclose(np.linalg.norm(qt), 1.0)
    assert np.isclose(quat_angle(q0, qt), t * quat_angle(q0, q1), atol=1e-7)


def test_slerp_broadcasts_over_a_time_vector():
    q0, q1 = random_quaternions(3, 2)
    out = quat_slerp(q0, q1, np.linspace(0.0, 1.0, 7))
    assert out.shape == (7, 4)
    assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)


@fast
@given(quaternions, quaternions)
def test_quat_angle_symmetric_and_sign_invariant(q1, q2):
    a = quat_angle(q1, q2)
    assert 0.0 <= a <= np.pi + 1e-12
    assert np.isclose(a, quat_angle(q2, q1), atol=1e-12)
    assert np.isclose(a, quat_angle(-q1, q2), atol=1e-12)
    assert np.isclose(a, quat_angle(q1, -q2), atol=1e-12)
    R_rel = quat_to_matrix(q1).T @ quat_to_matrix(q2)
    cos_a = np.clip((np.trace(R_rel) - 1.0) / 2.0, -1.0, 1.0)
    assert np.isclose(a, np.arccos(cos_a), atol=1e-6)


def test_quat_angle_is_precise_for_tiny_rotations():
    a = 1e-9
    q = np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])
    assert np.isclose(quat_angle(np.array([1.0, 0, 0, 0]), q), a, rtol=1e-6)


def test_random_quaternions_are_unit_canonical_and_seeded():
    q = random_quaternions(7, 1000)
    assert q.shape == (1000, 4)
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0)
    assert np.all(q[:, 0] >= 0.0)
    assert np.array_equal(q, random_quaternions(np.random.default_rng(7), 1000))
    assert np.array_equal(quat_canonical(-q), q)


def test_pose_functions_reject_bad_shapes_and_zero_quaternions():
    with pytest.raises(ConfigError, match="zero norm"):
        quat_normalize(np.zeros(4))
    with pytest.raises(ConfigError, match=r"\(\.\.\., 4\)"):
        quat_to_matrix(np.ones(3))
    with pytest.raises(ConfigError, match=r"\(\.\.\., 3, 3\)"):
        matrix_to_quat(np.eye(4))
    with pytest.raises(DdgError):
        pose_to_matrix(np.zeros(2), np.array([1.0, 0, 0, 0]))


# --- Gaussian ------------------------------------------------------------------------------------


def test_gaussian_logpdf_integrates_to_one_in_1d_and_2d():
    mu1, s1 = 0.3, 0.7
    f1 = lambda x: np.exp(gaussian_logpdf(np.array([x]), np.array([mu1]), s1))
    assert np.isclose(integrate.quad(f1, -np.inf, np.inf)[0], 1.0, atol=1e-9)
    mu2, s2 = np.array([0.1, -0.2]), 0.05
    f2 = lambda y, x: np.exp(gaussian_logpdf(np.array([x, y]), mu2, s2))
    lo, hi = mu2 - 12 * s2, mu2 + 12 * s2
    val = integrate.dblquad(f2, lo[0], hi[0], lo[1], hi[1], epsabs=1e-10)[0]
    assert np.isclose(val, 1.0, atol=1e-7)


def test_gaussian_logpdf_matches_scipy_multivariate_normal():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3))
    mu = np.array([0.2, -0.1, 0.5])
    for sigma in (0.01, 0.3, 2.0):
        ref = stats.multivariate_normal(mu, sigma**2 * np.eye(3)).logpdf(x)
        assert np.allclose(gaussian_logpdf(x, mu, sigma), ref, rtol=1e-12, atol=1e-9)


def test_gaussian_logpdf_broadcasts_points_against_kernels_with_per_kernel_sigma():
    rng = np.random.default_rng(1)
    x, mu, sigma = rng.normal(size=(6, 1, 3)), rng.normal(size=(1, 4, 3)), np.array([0.1, 1, 2, 3])
    out = gaussian_logpdf(x, mu, sigma)
    assert out.shape == (6, 4)
    ref = stats.multivariate_normal(mu[0, 2], 4.0 * np.eye(3)).logpdf(x[:, 0])
    assert np.allclose(out[:, 2], ref)


def test_gaussian_logpdf_rejects_bad_sigma_and_dimensions():
    with pytest.raises(ConfigError, match="sigma"):
        gaussian_logpdf(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ConfigError, match="mu"):
        gaussian_logpdf(np.zeros(3), np.zeros(2), 1.0)


# --- antipodal von Mises–Fisher on S³ ------------------------------------------------------------

MU = quat_normalize(np.array([0.6, -0.2, 0.7, 0.3]))


def _t_quaternion(t):
    """Unit quaternion with w = t, so its dot product with the identity is t."""
    t = np.asarray(t, dtype=np.float64)
    return np.stack([t, np.sqrt(1 - t**2), 0 * t, 0 * t], axis=-1)


@pytest.mark.parametrize("kappa", [0.0, 0.5, 5.0, 20.0])
def test_antipodal_vmf_integrates_to_one_over_s3_by_monte_carlo(kappa):
    u = random_quaternions(11, 200_000)
    vals = 2 * np.pi**2 * np.exp(antipodal_vmf_logpdf(u, MU, kappa))
    se = vals.std() / np.sqrt(len(vals))
    assert se < 0.03
    assert abs(vals.mean() - 1.0) < 5 * se + 1e-12


@pytest.mark.parametrize("kappa", [1.0, 200.0, 1e4, 1e6, 1e8])
def test_antipodal_vmf_integrates_to_one_by_quadrature(kappa):
    # ∫_{S³} f(mu·q) dσ = 4π ∫_{-1}^{1} f(t) √(1−t²) dt; Θ is even in t, so take s = 1 − t ∈ [0, 1].
    eye = np.array([1.0, 0, 0, 0])
    f = lambda s: (
        np.exp(antipodal_vmf_logpdf(_t_quaternion(1 - s), eye, kappa)) * np.sqrt(s * (2 - s))
    )
    pts = [c / kappa for c in (1, 10, 100) if c / kappa < 1]
    val = 8 * np.pi * integrate.quad(f, 0.0, 1.0, points=pts, limit=200, epsabs=1e-12)[0]
    assert np.isclose(val, 1.0, rtol=1e-7)


def test_antipodal_vmf_is_sign_invariant():
    q = random_quaternions(2, 100)
    for kappa in (0.3, 30.0, 3000.0):
        ref = antipodal_vmf_logpdf(q, MU, kappa)
        assert np.allclose(antipodal_vmf_logpdf(-q, MU, kappa), ref, rtol=1e-13)
        assert np.allclose(antipodal_vmf_logpdf(q, -MU, kappa), ref, rtol=1e-13)


@pytest.mark.parametrize("kappa", [0.1, 1.0, 5.0, 20.0, 100.0])
def test_antipodal_vmf_matches_naive_formula(kappa):
    q = random_quaternions(3, 200)
    t = q @ MU
    c4 = kappa / (4 * np.pi**2 * iv(1, kappa))
    naive = np.log(0.5 * c4 * np.exp(kappa * t) + 0.5 * c4 * np.exp(-kappa * t))
    assert np.allclose(antipodal_vmf_logpdf(q, MU, kappa), naive, rtol=1e-11, atol=1e-11)


def test_antipodal_vmf_is_uniform_at_zero_kappa_and_finite_at_huge_kappa():
    q = random_quaternions(4, 50)
    assert np.allclose(antipodal_vmf_logpdf(q, MU, 0.0), -np.log(2 * np.pi**2))
    assert np.allclose(antipodal_vmf_logpdf(q, MU, 1e-14), -np.log(2 * np.pi**2))
    for kappa in (1e4, 1e8, 1e12, 1e300):
        big = antipodal_vmf_logpdf(np.stack([MU, -MU, q[0]]), MU, kappa)
        assert np.all(np.isfinite(big))
        # Peak of a concentrated kernel: C4(κ)/2 · e^κ → κ^{3/2} / (2 (2π)^{3/2}), error O(1/κ).
        peak = 1.5 * np.log(kappa) - np.log(2 * (2 * np.pi) ** 1.5)
        assert np.isclose(big[0], peak, rtol=0, atol=1.0 / kappa)
        assert big[0] == big[1]
    # The large-κ series takes over from scipy's ive at κ = 1e6 without a jump.
    edge = antipodal_vmf_logpdf(MU, MU, 1e6 * np.array([1 - 1e-12, 1 + 1e-12]))
    assert abs(edge[1] - edge[0]) < 1e-11


def test_antipodal_vmf_broadcasts_queries_against_kernels():
    q, mu = random_quaternions(5, 6), random_quaternions(6, 3)
    kappa = np.array([0.0, 5.0, 1e4])
    out = antipodal_vmf_logpdf(q[:, None], mu[None], kappa)
    assert out.shape == (6, 3)
    assert np.allclose(out[:, 1], antipodal_vmf_logpdf(q, mu[1], 5.0))


def test_vmf_logpdf_integrates_to_one_on_s2():
    mu = np.array([0.0, 0.0, 1.0])
    for kappa in (0.0, 3.0, 300.0):
        f = lambda t, k=kappa: np.exp(vmf_logpdf(np.array([np.sqrt(1 - t * t), 0, t]), mu, k))
        assert np.isclose(2 * np.pi * integrate.quad(f, -1, 1, points=[0.99])[0], 1.0)


def test_kernels_reject_bad_kappa_and_non_unit_quaternions():
    with pytest.raises(ConfigError, match="kappa"):
        antipodal_vmf_logpdf(MU, MU, -1.0)
    with pytest.raises(ConfigError, match="kappa"):
        antipodal_vmf_logpdf(MU, MU, np.inf)
    with pytest.raises(ConfigError, match="unit"):
        antipodal_vmf_logpdf(2 * MU, MU, 1.0)
    with pytest.raises(ConfigError, match=r"\(\.\.\., 4\)"):
        antipodal_vmf_logpdf(MU[:3], MU, 1.0)


# --- pose kernel and KDE -------------------------------------------------------------------------


def test_se3_kernel_is_gaussian_times_antipodal_vmf_and_broadcasts():
    rng = np.random.default_rng(8)
    p, q = rng.normal(size=(5, 1, 3)) * 0.01, random_quaternions(1, 5)[:, None]
    mu_p, mu_q = rng.normal(size=(1, 4, 3)) * 0.01, random_quaternions(2, 4)[None]
    out = se3_kernel_logpdf(p, q, mu_p, mu_q, 0.005, np.array([1.0, 10, 100, 1000]))
    assert out.shape == (5, 4)
    ref = gaussian_logpdf(p[:, 0], mu_p[0, 3], 0.005)
    ref = ref + antipodal_vmf_logpdf(q[:, 0], mu_q[0, 3], 1e3)
    assert np.allclose(out[:, 3], ref)


def test_kde_logpdf_matches_direct_weighted_sum():
    rng = np.random.default_rng(9)
    logk = rng.normal(size=(7, 5)) * 3
    w = rng.random(5)
    direct = np.log(np.exp(logk) @ (w / w.sum()))
    assert np.allclose(kde_logpdf(logk, np.log(w)), direct)
    assert np.allclose(kde_logpdf(logk), np.log(np.exp(logk).mean(axis=1)))
    assert np.allclose(kde_logpdf(logk.T, np.log(w)[:, None], axis=0), direct)
    assert np.allclose(kde_logpdf(logk, np.log(w), normalize=False), np.log(np.exp(logk) @ w))


def test_kde_logpdf_handles_zero_weights_and_huge_log_densities():
    logk = np.array([[1000.0, 1001.0], [-2000.0, -2001.0]])
    lw = np.array([-np.inf, 0.0])
    assert np.allclose(kde_logpdf(logk, lw), [1001.0, -2001.0])
    assert np.isneginf(kde_logpdf(logk, np.full(2, -np.inf))).all()


# --- samplers ------------------------------------------------------------------------------------


class _Marginal:
    """Law of s = 1 − mu·x (or 1 − |mu·q| for the antipodal pair) tabulated by quadrature.

    Density ∝ e^{−κs} (s(2−s))^{(p−3)/2}, from f(t) ∝ e^{κt}(1−t²)^{(p−3)/2} on [−1, 1].
    """

    def __init__(self, kappa: float, p: int, antipodal: bool = False, k: int = 600):
        a = 0.5 * (p - 3)
        smax = 1.0 if antipodal else 2.0
        smax = min(smax, 80.0 / kappa) if kappa > 0 else smax  # e^{−80} tail is negligible
        if antipodal:
            h = lambda s: (np.exp(-kappa * s) + np.exp(-kappa * (2 - s))) * (s * (2 - s)) ** a
        else:
            h = lambda s: np.exp(-kappa * s) * (s * (2 - s)) ** a
        self.grid = smax * np.linspace(0.0, 1.0, k + 1) ** 2
        pieces = [(lo, hi) for lo, hi in zip(self.grid[:-1], self.grid[1:], strict=True)]
        mass = np.array([integrate.quad(h, lo, hi, epsabs=0, epsrel=1e-10)[0] for lo, hi in pieces])
        first = [integrate.quad(lambda s: s * h(s), lo, hi, epsabs=0)[0] for lo, hi in pieces]
        self.cdf_grid = np.concatenate([[0.0], np.cumsum(mass)]) / mass.sum()
        self.mean = float(np.sum(first) / mass.sum())

    def cdf(self, s):
        return np.interp(s, self.grid, self.cdf_grid)


def _check_law(s, law: _Marginal):
    se = s.std() / np.sqrt(len(s))
    assert abs(s.mean() - law.mean) < 4 * se, (s.mean(), law.mean, se)
    assert stats.kstest(s, law.cdf).pvalue > 1e-3


@pytest.mark.parametrize("p", [3, 4])
@pytest.mark.parametrize("kappa", [0.5, 5.0, 50.0, 200.0])
def test_vmf_sampler_matches_marginal_density(p, kappa):
    mu = np.zeros(p)
    mu[-1] = 1.0
    mu = quat_normalize(mu + 0.3) if p == 4 else mu
    x = sample_vmf(100 + p, mu, kappa, n=20_000)
    assert x.shape == (20_000, p)
    assert np.allclose(np.linalg.norm(x, axis=-1), 1.0)
    _check_law(1.0 - x @ mu, _Marginal(kappa, p))


@pytest.mark.parametrize("kappa", [0.5, 5.0, 50.0, 200.0])
def test_antipodal_vmf_sampler_matches_marginal_density(kappa):
    q = sample_antipodal_vmf(7, MU, kappa, n=20_000)
    _check_law(1.0 - np.abs(q @ MU), _Marginal(kappa, 4, antipodal=True))
    assert abs(np.mean(q @ MU < 0) - 0.5) < 0.02


def test_vmf_sampler_is_uniform_at_zero_kappa():
    # Archimedes: on S² the height of a uniform point is uniform on [−1, 1].
    x = sample_vmf(1, np.array([0.0, 0.0, 1.0]), 0.0, n=20_000)
    assert stats.kstest(x[:, 2], stats.uniform(-1, 2).cdf).pvalue > 1e-3
    assert np.allclose(x.mean(axis=0), 0.0, atol=0.03)


@pytest.mark.parametrize("p", [2, 4, 7])
def test_vmf_sampler_is_stable_at_huge_kappa(p):
    mu = np.eye(p)[0]
    kappa = 1e4
    x = sample_vmf(2, mu, kappa, n=20_000)
    assert np.all(np.isfinite(x))
    assert np.allclose(np.linalg.norm(x, axis=-1), 1.0)
    # κ(1 − t) → Gamma((p−1)/2, 1) as κ → ∞; the O(1/κ) bias is far below the standard error.
    ks = kappa * (1.0 - x @ mu)
    assert np.all(ks >= 0.0)
    se = ks.std() / np.sqrt(len(ks))
    assert abs(ks.mean() - 0.5 * (p - 1)) < 4 * se
    assert stats.kstest(ks, stats.gamma(0.5 * (p - 1)).cdf).pvalue > 1e-3


def test_batched_vmf_samples_concentrate_around_their_own_mean():
    # Rotations 90°–180° apart, rotated as a whole by an arbitrary quaternion.
    mu = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0.5, 0.5, 0.5, 0.5]])
    mu = quat_multiply(MU, mu)
    kappa = np.array([50.0, 200.0, 1e3, 1e4, 100.0])
    x = sample_antipodal_vmf(4, mu, kappa, n=2_000)
    assert x.shape == (2_000, 5, 4)
    dots = np.abs(np.einsum("nbi,ci->nbc", x, mu))  # (n, own batch, every mu)
    assert np.mean(np.argmax(dots, axis=-1) == np.arange(5), axis=0).min() > 0.99
    assert np.all(np.argmax(dots.mean(axis=0), axis=-1) == np.arange(5))
    mean_s = 1.0 - dots[:, np.arange(5), np.arange(5)].mean(axis=0)
    assert np.allclose(mean_s * kappa, 1.5, rtol=0.15)


def test_vmf_sampler_shapes_broadcast_mu_against_kappa():
    mu = np.array([1.0, 0.0, 0.0])
    assert sample_vmf(0, mu, 1.0).shape == (3,)
    assert sample_vmf(0, mu, np.ones((2, 3))).shape == (2, 3, 3)
    assert sample_vmf(0, np.tile(mu, (4, 1)), 1.0, n=5).shape == (5, 4, 3)
    assert sample_vmf(0, mu, 1.0, n=0).shape == (0, 3)


def test_samplers_are_reproducible_from_a_seed():
    mu, kappa = random_quaternions(0, 3), np.array([0.0, 10.0, 1e4])
    a = sample_antipodal_vmf(42, mu, kappa, n=100)
    assert np.array_equal(a, sample_antipodal_vmf(np.random.default_rng(42), mu, kappa, n=100))
    assert not np.array_equal(a, sample_antipodal_vmf(43, mu, kappa, n=100))
    assert np.array_equal(sample_vmf(5, mu, kappa, n=10), sample_vmf(5, mu, kappa, n=10))


def test_antipodal_sampler_canonical_option_returns_non_negative_w():
    q = sample_antipodal_vmf(1, MU, 0.5, n=1_000, canonical=True)
    assert np.all(q[:, 0] >= 0.0)


def test_samplers_reject_bad_arguments():
    with pytest.raises(ConfigError, match="unit"):
        sample_vmf(0, np.array([1.0, 1.0, 0.0]), 1.0)
    with pytest.raises(ConfigError, match="kappa"):
        sample_vmf(0, np.array([1.0, 0.0, 0.0]), -2.0)
    with pytest.raises(ConfigError, match="n must"):
        sample_vmf(0, np.array([1.0, 0.0, 0.0]), 1.0, n=-1)
    with pytest.raises(ConfigError, match=r"\(\.\.\., 4\)"):
        sample_antipodal_vmf(0, np.array([1.0, 0.0, 0.0]), 1.0)
