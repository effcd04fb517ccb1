"""ddg.opt: GA1-GA3 and SA1-SA3 on toy objectives, the table check, tune_top."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ddg.em import EMConfig, EMRanker, build_model
from ddg.errors import ConfigError
from ddg.opt import (
    GAConfig,
    SAConfig,
    TableCollision,
    gradient_ascent,
    perturb,
    simulated_annealing,
    tune_top,
)

torch.set_num_threads(1)

LO, HI = np.full(20, 0.0873), np.full(20, 1.4835)
TARGET = np.array([0.05, -0.03, 0.45])


def _start() -> np.ndarray:
    w = np.zeros((10, 27))
    w[:, :3] = [0.0, 0.0, 0.5] + np.linspace(0, 0.02, 10)[:, None]
    w[:, 3] = 1.0
    w[:, 7:] = np.linspace(0.2, 0.6, 10)[:, None]
    return w


def toy_objective(g: torch.Tensor) -> torch.Tensor:
    """Smooth in the mean waypoint position and in the joints: a bump at TARGET, q = 1."""
    w = g[:, :270].reshape(-1, 10, 27)
    p = w[:, :, :3].mean(1)
    d2 = ((p - torch.as_tensor(TARGET, dtype=g.dtype)) ** 2).sum(-1)
    j2 = ((w[:, :, 7:] - 1.0) ** 2).mean((1, 2))
    return torch.exp(-d2 / (2 * 0.05**2)) * torch.exp(-j2)


@pytest.mark.parametrize("method", ["ga1", "ga2", "ga3"])
def test_ga_raises_score_monotonically_on_smooth_toy(method):
    r = gradient_ascent(toy_objective, _start(), 2, (LO, HI), GAConfig(method=method))
    assert r.path.shape == (51, 10, 27) and r.scores.shape == (51,)
    assert np.all(np.diff(r.scores) > 0)
    assert r.score == r.scores[-1] and r.grasp_type == 2
    moved = r.waypoints - _start()
    assert np.any(moved[:, :3] != 0) == (method != "ga2")
    assert np.any(moved[:, 7:] != 0) == (method != "ga1")
    if method == "ga1":  # one common shift for all waypoints
        assert np.allclose(moved[:, :3], moved[0, :3])
    assert np.all((r.path[..., 7:] >= LO) & (r.path[..., 7:] <= HI))


def test_ga_is_deterministic():
    a = gradient_ascent(toy_objective, _start(), 0, (LO, HI))
    b = gradient_ascent(toy_objective, _start(), 0, (LO, HI))
    assert np.array_equal(a.path, b.path)


def test_ga_clamps_joints_to_limits():
    hi = np.full(20, 0.61)
    r = gradient_ascent(toy_objective, _start(), 0, (LO, hi), GAConfig(method="ga2", lr_joint=5.0))
    assert r.path[..., 7:].max() <= 0.61 + 1e-12


def test_sa_never_accepts_a_table_colliding_move():
    start = _start()
    # Moves raising the mean x by more than 1 mm "hit the table"; the toy wants larger x.
    collides = lambda w: w[:, 0].mean() > start[:, 0].mean() + 0.001
    r = simulated_annealing(
        toy_objective, start, 0, (LO, HI), collides, SAConfig(method="sa1"), rng=0
    )
    assert r.rejected_collisions > 0
    assert not any(collides(w) for w in r.path[1:])
    assert not collides(r.waypoints)


def test_sa_runs_at_most_five_iterations_of_twenty():
    calls = []

    def objective(g):
        calls.append(len(g))
        return toy_objective(g)

    r = simulated_annealing(objective, _start(), 0, (LO, HI), None, SAConfig(method="sa3"), rng=0)
    assert calls[0] == 1 and all(c == 20 for c in calls[1:])
    assert r.n_iterations == len(calls) - 1 <= 5
    assert np.all(np.diff(np.maximum.accumulate(r.scores)) >= 0)
    assert r.score == r.scores.max()


def test_sa_stops_after_three_iterations_without_improvement():
    flat = lambda g: torch.full((len(g),), 0.5)
    r = simulated_annealing(flat, _start(), 0, (LO, HI), None, SAConfig(), rng=0)
    assert r.n_iterations == 3 and r.stopped_early


def test_sa_is_deterministic_for_a_seed():
    a = simulated_annealing(toy_objective, _start(), 0, (LO, HI), None, SAConfig(), rng=7)
    b = simulated_annealing(toy_objective, _start(), 0, (LO, HI), None, SAConfig(), rng=7)
    c = simulated_annealing(toy_objective, _start(), 0, (LO, HI), None, SAConfig(), rng=8)
    assert np.array_equal(a.path, b.path) and np.array_equal(a.scores, b.scores)
    assert not np.array_equal(a.path, c.path)


def test_sa2_scales_final_joints_and_interpolates_from_fixed_start():
    w = _start()
    m = perturb(w, "sa2", np.random.default_rng(0), 0.001, 0.001, LO, HI)
    assert np.array_equal(m[:, :7], w[:, :7])
    assert np.array_equal(m[0, 7:], w[0, 7:])
    ratio = m[-1, 7:] / w[-1, 7:]
    assert np.allclose(ratio, ratio[0]) and ratio[0] != 1.0
    t = np.linspace(0, 1, 10)[:, None]
    assert np.allclose(m[:, 7:], w[0, 7:] + t * (m[-1, 7:] - w[0, 7:]))


def test_sa1_shifts_all_positions_equally():
    w = _start()
    m = perturb(w, "sa1", np.random.default_rng(0), 0.001, 0.001, LO, HI)
    d = m[:, :3] - w[:, :3]
    assert np.allclose(d, d[0]) and np.array_equal(m[:, 3:], w[:, 3:])


@pytest.fixture(scope="module")
def hand():
    from ddg.hands import load_hand

    return load_hand("dlr2")


T_DOWN = np.array([[1.0, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]])


def test_table_collision_default_check(hand):
    check = TableCollision(hand, T_DOWN)
    w = _start()
    assert not check(w)  # wrist 0.5 m above the table, fingers pointing down
    low = w.copy()
    low[:, 2] = 0.97  # wrist 3 cm above the table, fingers reach below it
    assert check(low)
    assert list(check.batch(np.stack([w, low]))) == [False, True]


def test_tune_top_starts_from_the_top_ranked_candidate(hand):
    m = build_model(EMConfig(arch="em1", preset="lite"), seed=0).eval()
    ranker = EMRanker(m)
    rng = np.random.default_rng(0)
    image = rng.random((224, 224, 3), dtype=np.float32)
    cands = np.stack([_start() for _ in range(6)])
    cands[:, :, :3] += rng.normal(0, 0.01, (6, 1, 3))
    types = np.arange(6)
    top = int(np.argmax(ranker.score(image, cands, types)))
    r = tune_top("sa3", ranker, image, cands, types, hand, T_world_cam=T_DOWN, rng=0)
    assert np.array_equal(r.path[0], cands[top]) and r.grasp_type == top
    g = tune_top("ga1", ranker, image, cands, types, hand, ga=GAConfig(method="ga1", iterations=3))
    assert g.path.shape == (4, 10, 27) and np.array_equal(g.path[0], cands[top])
    with pytest.raises(ConfigError, match="known"):
        tune_top("ga4", ranker, image, cands, types, hand)
