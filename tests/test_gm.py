"""GM1: contact, configuration and query models, generation, proposals and their files."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh

from ddg.errors import ConfigError, SensingError
from ddg.geometry import (
    matrix_to_quat,
    quat_angle,
    quat_multiply,
    quat_to_matrix,
    random_quaternions,
)
from ddg.gm import (
    GM1,
    GM1Params,
    GraspModel,
    Proposals,
    hand_points,
    learn_grasp_model,
    object_model,
    transfer,
)
from ddg.gm._generate import generate_grasps, generate_grasps_batch
from ddg.gm._query import DensityIndex
from ddg.gm._synthetic import synthetic_can_demonstration
from ddg.hands import fk, link_meshes, load_hand

FAST = GM1Params(n_candidates=60, n_steps=12)


@pytest.fixture(scope="module")
def hand():
    return load_hand("dlr2")


@pytest.fixture(scope="module")
def demo_and_capture():
    return synthetic_can_demonstration(0)


@pytest.fixture(scope="module")
def demo(demo_and_capture):
    return demo_and_capture[0]


@pytest.fixture(scope="module")
def model(demo):
    return learn_grasp_model(demo)


@pytest.fixture(scope="module")
def demo_om(demo):
    return object_model(demo.cloud, demo.viewpoints, demo.view_index)


@pytest.fixture(scope="module")
def near_view(demo_and_capture):
    """The unseen view whose camera azimuth is closest to the demonstration's first view."""
    demo, cap = demo_and_capture
    az = lambda p: math.atan2(p[1], p[0])  # noqa: E731
    a0 = az(cap.views[0].view.position)
    unseen = cap.views[len(demo.viewpoints) :]
    return min(unseen, key=lambda v: abs(math.remainder(az(v.view.position) - a0, 2 * math.pi)))


@pytest.fixture(scope="module")
def proposals(model, near_view):
    return GM1([model]).propose(near_view.cloud.points, near_view.view.position, 0)


def _random_nearby(T: np.ndarray, rng: np.random.Generator, n: int, dp: float, angle: float):
    """n poses around T: positions N(0, dp) m, orientations turned by up to ``angle`` rad."""
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    th = angle * rng.random(n)
    q = np.concatenate([np.cos(th / 2)[:, None], np.sin(th / 2)[:, None] * axis], axis=1)
    out = np.repeat(T[None], n, axis=0)
    out[:, :3, :3] = quat_to_matrix(q) @ T[:3, :3]
    out[:, :3, 3] += dp * rng.standard_normal((n, 3))
    return out


def test_learning_finds_palm_thumb_and_finger_contacts(model, hand):
    assert "palm" in model.links and len(model.links) >= 3
    assert all(len(c) >= model.params.min_contact_points for c in model.contacts)
    assert list(model.links) == [n for n in hand.links if n in model.links]


def test_contact_model_has_weight_only_within_delta(model, demo, demo_om, hand):
    delta, lam = model.params.delta, model.params.lambda_
    T = fk(hand, demo.grasp)
    meshes = link_meshes(hand, "collision")
    for c in model.contacts:
        assert np.all(c.distances < delta)
        np.testing.assert_allclose(c.weights, np.exp(-lam * c.distances**2))
        posed = meshes[c.link].copy().apply_transform(T[hand.links.index(c.link)])
        _, d_all, _ = trimesh.proximity.closest_point(posed, demo_om.points)
        inside = posed.contains(demo_om.points)
        d_all = np.where(inside, 0.0, d_all)
        # Exactly the features within δ carry weight; everything beyond has none.
        assert len(c) == int(np.sum(d_all < delta))
        _, d_model, _ = trimesh.proximity.closest_point(posed, c.points)
        assert np.all(d_model < delta + 1e-9)


def test_contact_model_u_maps_feature_frames_to_the_link_pose(model, demo, demo_om, hand):
    c = model.contacts[0]
    T_link = fk(hand, demo.grasp)[hand.links.index(c.link)]
    d, j = demo_om.tree.query(c.points)
    assert np.all(d == 0.0)
    # u = T_feature⁻¹ T_link, so T_feature · u gives back T_link for every kernel.
    np.testing.assert_allclose(
        demo_om.frames[j] @ c.u, np.broadcast_to(T_link, c.u.shape), atol=1e-9
    )


def test_query_density_peaks_at_the_demonstrated_link_poses(model, demo, demo_om, hand):
    T = fk(hand, demo.grasp)
    rng = np.random.default_rng(1)
    for i, c in enumerate(model.contacts):
        qd = transfer(c, demo_om, i)
        T_true = T[hand.links.index(c.link)]
        at_true = float(qd.evaluate(T_true[None])[0])
        nearby = qd.evaluate(_random_nearby(T_true, rng, 300, 0.02, np.radians(30)))
        assert at_true > np.median(nearby) + 5.0, c.link
        s = qd.sample(2, 2000)[:, :3, 3]
        d = np.linalg.norm(s - T_true[:3, 3], axis=1)
        # The can is round, so samples ring it (and flip it, the frame's sign ambiguity); a
        # share of them sits at the demonstrated pose and all stay close to the can.
        assert np.mean(d < 0.03) > 0.02 and d.min() < 0.01, c.link
        assert np.quantile(d, 0.9) < 0.3, c.link


def test_truncated_query_evaluation_matches_the_dense_sum_near_kernels(model, demo_om):
    qd = transfer(model.contacts[0], demo_om, 0)
    rng = np.random.default_rng(3)
    T = qd.sample(rng, 400)
    fast, dense = qd.evaluate(T), qd.evaluate_dense(T)
    assert np.all(fast <= dense + 1e-9)
    # Left out: kernels beyond 3 bandwidths (< e^-4.5 each). On the dense contact model of the
    # can demonstration they add up to ~5 % at the median sample (0.050 nats measured).
    assert np.median(dense - fast) < 0.1 and np.quantile(dense - fast, 0.9) < 0.5


def test_density_index_evaluates_each_density_as_alone(model, demo_om):
    qds = [transfer(c, demo_om, i) for i, c in enumerate(model.contacts[:3])]
    index = DensityIndex(qds)
    rng = np.random.default_rng(4)
    T = np.concatenate([qd.sample(rng, 200) for qd in qds])
    T[:, :3, 3] += 0.01 * rng.standard_normal((len(T), 3))  # near and tail poses
    which = rng.integers(0, len(qds), len(T))
    p, q = T[:, :3, 3], matrix_to_quat(T[:, :3, :3])
    got = index.evaluate_pq(which, p, q)
    alone = np.array([qds[w].evaluate(t[None])[0] for w, t in zip(which, T, strict=True)])
    np.testing.assert_allclose(got, alone, rtol=0, atol=1e-9)
    d = np.abs(index.evaluate_pq(which, p, q, tail_eps=0.5) - got)  # approximate tails only
    assert np.median(d) < 1e-9 and np.quantile(d, 0.95) < 0.5, np.quantile(d, [0.5, 0.95])


def test_batched_generation_matches_each_model_alone(model, near_view, hand):
    om = object_model(near_view.cloud.points, near_view.view.position)
    qds = [transfer(c, om, i) for i, c in enumerate(model.contacts)]
    spec = (model.config, qds, model.masses)
    both = generate_grasps_batch(hand, [spec, spec], [1, 2], FAST, n_keep=5)
    for got, seed in zip(both, (1, 2), strict=True):
        alone = generate_grasps(hand, model.config, qds, model.masses, seed, FAST, n_keep=5)
        np.testing.assert_allclose(got.grasps, alone.grasps, atol=1e-9)
        np.testing.assert_allclose(got.energy, alone.energy, atol=1e-9)
    assert not np.allclose(both[0].grasps, both[1].grasps)


def test_query_density_weights_are_normalised(model, demo_om):
    qd = transfer(model.contacts[1], demo_om, 5)
    assert 0 < len(qd) <= model.params.n_query_kernels
    assert np.isclose(qd.weights.sum(), 1.0)


def test_config_model_mode_is_the_grasp_and_samples_lie_on_the_closing_path(model, demo):
    cm = model.config
    np.testing.assert_allclose(cm.mode(), np.clip(demo.grasp_config, cm.lower, cm.upper))
    path = cm.centres
    assert cm.logpdf(demo.grasp_config) > cm.logpdf(demo.pregrasp_config) + 5.0
    h = cm.sample(0, 2000)
    assert np.all((h >= cm.lower) & (h <= cm.upper))
    # Distance to the nearest path point: the kernel noise, not a stray configuration.
    d = np.linalg.norm(h[:, None] - path[None], axis=-1).min(axis=1)
    assert np.quantile(d, 0.99) < 4.0 * cm.sigma * np.sqrt(cm.dim)
    # The closing coordinate of the samples stays within [−β, β] around h^g (± kernel noise).
    dirn = demo.pregrasp_config - demo.grasp_config
    gamma = (h - demo.grasp_config) @ dirn / (dirn @ dirn)
    assert abs(np.median(gamma)) < 0.1 and np.quantile(np.abs(gamma), 0.95) < cm.beta + 0.15


def test_generation_is_deterministic_for_a_seed(model, near_view):
    gm1 = GM1([model], FAST)
    pts, vp = near_view.cloud.points, near_view.view.position
    a, b = gm1.propose(pts, vp, 7), gm1.propose(pts, vp, np.random.default_rng(7))
    c = gm1.propose(pts, vp, 8)
    assert np.array_equal(a.waypoints, b.waypoints) and np.array_equal(a.likelihood, b.likelihood)
    assert not np.array_equal(a.waypoints, c.waypoints)


def test_generated_grasps_land_near_the_demonstrated_grasp(proposals, demo):
    """Up to the can's symmetries: any turn about its vertical axis, and (the can is grasped at
    mid-height) the hand turned half a turn about its palm normal, fingers the other way."""
    top = proposals.grasps[proposals.best(10)]
    axis = np.r_[demo.cloud[:, :2].mean(0), 0.0]  # the multi-view cloud is centred on the axis
    az = lambda v: np.arctan2(v[..., 1], v[..., 0])  # noqa: E731
    turn = az(demo.grasp[:3] - axis) - az(top[:, :3] - axis)
    c, s = np.cos(turn), np.sin(turn)
    Rz = np.zeros((len(top), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    p = np.einsum("nij,nj->ni", Rz, top[:, :3] - axis) + axis
    R = Rz @ quat_to_matrix(top[:, 3:7])
    d = np.linalg.norm(p - demo.grasp[:3], axis=1)
    q = demo.grasp[3:7]
    flipped = quat_multiply(q, np.array([0.0, 1.0, 0.0, 0.0]))  # pi about the wrist x (normal)
    qs = matrix_to_quat(R)
    a = np.degrees(np.minimum(quat_angle(qs, q), quat_angle(qs, flipped)))
    assert np.any((d < 0.03) & (a < 30)), (d.round(3), a.round())
    # Not every pose passes: the same poses shifted 5 cm along the can's axis do not.
    assert not np.any((np.linalg.norm(p + [0, 0, 0.05] - demo.grasp[:3], axis=1) < 0.03) & (a < 30))


def test_proposals_are_ranked_trajectories_ending_at_the_grasp(proposals, model, hand):
    m = len(proposals)
    assert m == 10 and proposals.waypoints.shape == (m, 10, hand.waypoint_dim)
    assert sorted(proposals.rank) == list(range(m))
    best = proposals.best(m)
    assert np.all(np.diff(proposals.likelihood[best]) <= 0)
    w = proposals.waypoints
    np.testing.assert_allclose(w[:, 0, 7:], np.tile(model.config.pregrasp, (m, 1)))
    hand.validate_waypoints(w)
    # The first waypoint backs off 0.1 m against the palm normal.
    n = quat_to_matrix(w[:, -1, 3:7]) @ hand.palm_normal
    np.testing.assert_allclose(np.sum((w[:, -1, :3] - w[:, 0, :3]) * n, axis=1), 0.1)
    assert np.all(proposals.grasp_type == model.grasp_type)
    samples = proposals.query_samples(model.grasp_type)
    assert set(samples) == set(model.links)
    for pos, wts in samples.values():
        assert pos.shape == (len(wts), 3) and np.isclose(wts.sum(), 1.0, atol=1e-4)


def test_grasps_do_not_go_below_the_table(proposals, hand):
    T = fk(hand, proposals.grasps)
    assert np.all(T[..., 2, 3] > 0.0)


def _path_low(props, hand, params, k=12) -> np.ndarray:
    """Lowest GM hand point along each proposal's straight approach (k poses), m."""
    pts, owner = hand_points(hand, params)
    w = props.waypoints  # (M, W, 7+D): straight line, orientation fixed, joints linear
    u = np.linspace(0.0, 1.0, k)[:, None, None]
    path = w[None, :, 0] + u * (w[None, :, -1] - w[None, :, 0])  # (k, M, 7+D)
    T = fk(hand, path.reshape(-1, w.shape[2]))  # (k·M, L, 4, 4)
    Tp = T[:, owner]  # (k·M, P, 4, 4): each point's link pose
    x = np.einsum("npij,pj->npi", Tp[..., :3, :3], pts) + Tp[..., :3, 3]
    return x[..., 2].min(axis=1).reshape(k, -1).min(axis=0)


def test_the_whole_approach_path_is_checked_against_the_table(model, near_view, hand):
    # A table 4 cm up makes many survivors' approaches dip into it; the search is the same
    # either way, so only the final choice and the energies may differ.
    high = dataclasses.replace(FAST, n_candidates=200, table_z=0.04)  # 20 survivors, keep 10
    runs = {}
    for k in (0, 12):
        gm = GM1([model], dataclasses.replace(high, approach_path_checks=k))
        runs[k] = gm.propose(near_view.cloud.points, near_view.view.position, 0, per_type=10)
    clear = {k: _path_low(p, hand, high) >= high.table_z for k, p in runs.items()}
    assert clear[12].sum() > clear[0].sum()
    # A clear path keeps its energy: the same grasp scores the same in both runs.
    for i in np.flatnonzero(clear[12]):
        j = np.flatnonzero(np.all(np.isclose(runs[0].waypoints, runs[12].waypoints[i]), (1, 2)))
        if len(j):
            assert runs[0].likelihood[j[0]] == pytest.approx(runs[12].likelihood[i], abs=1e-6)


def test_grasps_that_touch_the_table_on_their_approach_are_not_proposed(model, near_view, hand):
    high = dataclasses.replace(FAST, n_candidates=20, table_z=0.02)  # 6 of 10 kept dip below
    pts, vp = near_view.cloud.points, near_view.view.position
    kept = GM1([model], high).propose(pts, vp, 0, per_type=10)
    assert np.all(_path_low(kept, hand, high) >= high.table_z - 1e-9)
    every = GM1([model], dataclasses.replace(high, drop_table_contacts=False))
    full = every.propose(pts, vp, 0, per_type=10)
    assert len(full) > len(kept) and np.any(_path_low(full, hand, high) < high.table_z)
    with pytest.raises(SensingError, match="touches the table on its approach"):
        GM1([model], dataclasses.replace(high, table_z=1.0)).propose(pts, vp, 0, per_type=10)


@pytest.mark.parametrize("n", [0, 10, 249])
def test_propose_rejects_an_empty_or_too_small_cloud(model, n):
    pts = np.random.default_rng(0).normal(0, 0.03, (n, 3)) + [0, 0, 0.06]
    with pytest.raises(SensingError, match=f"has {n} points; GM1 needs at least 250"):
        GM1([model]).propose(pts, np.array([0.5, 0, 0.5]), 0)


def test_propose_rejects_a_malformed_cloud(model):
    with pytest.raises(SensingError, match=r"\(N, 3\)"):
        GM1([model]).propose(np.zeros((300, 2)), np.array([0.5, 0, 0.5]), 0)


def test_grasp_model_and_gm1_round_trip_through_npz(tmp_path, model, near_view):
    back = GraspModel.load(model.save(tmp_path / "m.npz"))
    assert back.name == model.name and back.links == model.links and back.params == model.params
    for c0, c1 in zip(model.contacts, back.contacts, strict=True):
        for f in ("u", "curvatures", "weights", "points", "distances"):
            assert np.array_equal(getattr(c0, f), getattr(c1, f))
    assert np.array_equal(back.config.centres, model.config.centres)
    gm_a = GM1([model, dataclasses.replace(model, name="copy", grasp_type=3)], FAST)
    gm_b = GM1.load(gm_a.save(tmp_path / "gm1.npz"))
    pts, vp = near_view.cloud.points, near_view.view.position
    pa, pb = gm_a.propose(pts, vp, 1, per_type=3), gm_b.propose(pts, vp, 1, per_type=3)
    assert np.array_equal(pa.waypoints, pb.waypoints) and len(pa) == 6
    assert set(pa.grasp_type) == {3, model.grasp_type}


def test_proposals_round_trip_through_npz(tmp_path, proposals):
    back = Proposals.load(proposals.save(tmp_path / "p.npz"))
    for f in ("waypoints", "grasp_type", "likelihood", "rank", "model_index", "density_link"):
        assert np.array_equal(getattr(back, f), getattr(proposals, f)), f
    assert back.links == proposals.links and back.model_names == proposals.model_names
    with np.load(tmp_path / "p.npz", allow_pickle=False) as z:
        assert "meta" in z.files


def test_load_rejects_a_file_that_is_not_a_model(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros(3))
    from ddg.errors import DdgError

    with pytest.raises(DdgError, match="not a"):
        GraspModel.load(tmp_path / "x.npz")
    with pytest.raises(DdgError, match="not a"):
        Proposals.load(tmp_path / "x.npz")


def test_params_validate_their_fields():
    with pytest.raises(ConfigError, match="sigma_p"):
        GM1Params(sigma_p=0.0)
    with pytest.raises(ConfigError, match="prune_at"):
        GM1Params(prune_at=(0.5,), prune_keep=(0.5, 0.5))
    p = GM1Params(beta=0.3)
    assert GM1Params.from_dict(p.to_dict()) == p


def test_object_model_density_is_higher_on_the_surface(demo_om):
    i = np.arange(0, len(demo_om), 97)
    on = demo_om.logpdf(demo_om.points[i], demo_om.quats[i], demo_om.curvatures[i])
    off = demo_om.logpdf(
        demo_om.points[i] + 0.02 * demo_om.normals[i],
        random_quaternions(0, len(i)),
        demo_om.curvatures[i],
    )
    assert np.median(on - off) > 5.0


def test_top_proposal_lifts_the_can_in_the_simulator(proposals, demo):
    from ddg.scene import Scene
    from ddg.sim import model_for_scene, simulate

    result = simulate(
        model_for_scene(Scene.from_dict(demo.scene)), proposals.waypoints[proposals.best()[0]]
    )
    assert result.outcome == "success", result.cause


def test_concurrent_saves_of_one_model_never_clash(tmp_path, model):
    """Workers that learn the shipped GM at once all write its cache file; none may fail."""
    from concurrent.futures import ThreadPoolExecutor

    path = tmp_path / "gm1.npz"
    with ThreadPoolExecutor(4) as ex:
        list(ex.map(lambda _: GM1([model]).save(path), range(8)))
    assert GM1.load(path).models[0].name == model.name
    assert [p.name for p in tmp_path.iterdir()] == ["gm1.npz"]  # no temp file left behind
