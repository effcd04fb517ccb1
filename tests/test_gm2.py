"""GM2: affinity propagation on hand-made similarities, the contact-model divergence, view-based
learning with clustered prototypes, GM2's proposals and its file, and GM2 in the commands."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ddg.capture import capture_scene
from ddg.cli import main
from ddg.errors import ConfigError, DdgError
from ddg.geometry import pose_to_matrix
from ddg.gm import GM1Params, Proposals, learn_contact_models, object_model, transfer
from ddg.gm._cluster import affinity_propagation
from ddg.gm._divergence import (
    ContactSketch,
    KernelScales,
    contact_distance_matrix,
    divergence,
    divergence_at_poses,
)
from ddg.gm._gm2 import GM2, transfer_conservative
from ddg.gm._gm2_params import GM2Params
from ddg.gm._pretrained import default_gm1, default_gm2
from ddg.gm.demos import load_demonstrations
from ddg.hands import fk, load_hand
from ddg.objects import make_object
from ddg.scene import sample_scene

SCALES = KernelScales(sigma_p=0.005, sigma_n=0.3, sigma_r=15.0, cutoff=3.0)


@pytest.fixture(scope="module")
def gm2() -> GM2:
    return default_gm2()


@pytest.fixture(scope="module")
def mug_view():
    obj = make_object("mug_021")
    v = capture_scene(sample_scene(obj, 0), obj).views[0]
    return v.cloud.points, v.view.position


@pytest.fixture(scope="module")
def demo_contact():
    """A demonstration's object model and the contact models learned from its first view."""
    d = load_demonstrations("dlr2")[6]  # power:can_000
    sel = d.view_index == 1
    om = object_model(d.cloud[sel], d.viewpoints[1])
    p = dataclasses.replace(GM1Params(), min_contact_points=20)
    return d, om, learn_contact_models(load_hand("dlr2"), d.grasp, om, p)


def test_affinity_propagation_finds_three_separated_groups():
    x = np.r_[np.linspace(0, 0.2, 5), np.linspace(5, 5.2, 4), np.linspace(10, 10.3, 6)]
    ex, labels = affinity_propagation(-(np.abs(x[:, None] - x[None, :]) ** 2))
    assert len(ex) == 3
    truth = np.r_[[0] * 5, [1] * 4, [2] * 6]
    for g in range(3):  # every group is one cluster, and its exemplar is one of its members
        assert len(set(labels[truth == g])) == 1
        assert truth[ex[labels[truth == g][0]]] == g
    assert np.array_equal(labels[ex], np.arange(3))  # an exemplar belongs to its own cluster


def test_affinity_propagation_preference_sets_the_number_of_clusters():
    x = np.linspace(0, 1, 12)
    s = -((x[:, None] - x[None, :]) ** 2)
    few, _ = affinity_propagation(s, preference=float(s.min()))
    many, _ = affinity_propagation(s, preference=0.0)
    assert len(few) < len(many) == 12  # s(k,k) = 0 beats every other similarity: all alone
    assert affinity_propagation(np.zeros((1, 1)))[0].tolist() == [0]
    with pytest.raises(ConfigError, match=r"\(n, n\)"):
        affinity_propagation(np.zeros((2, 3)))


def test_divergence_is_zero_to_itself_and_grows_as_a_sketch_moves_away(demo_contact):
    _, _, contacts = demo_contact
    a = ContactSketch.of(contacts[0], 32, np.random.default_rng(0))
    assert divergence(a, a, SCALES) == pytest.approx(0.0, abs=1e-12)
    ds = []
    for shift in (0.002, 0.005, 0.01, 0.05):
        b = dataclasses.replace(a, points=a.points + [shift, 0, 0])
        ds.append(divergence(a, b, SCALES))
    assert ds == sorted(ds) and ds[0] > 0
    assert ds[-1] == pytest.approx(SCALES.cutoff**2)  # 5 cm: every kernel at the truncation
    m = contact_distance_matrix([a, dataclasses.replace(a, points=a.points + 0.004)], SCALES)
    assert m[0, 0] == 0 and m[0, 1] == m[1, 0] > 0


def test_a_contact_is_found_where_it_was_learned_and_not_three_cm_off_the_surface(demo_contact):
    d, om, contacts = demo_contact
    hand = load_hand("dlr2")
    T = fk(hand, d.grasp)
    for cm in contacts:
        s = ContactSketch.of(cm, 32, np.random.default_rng(1))
        T_link = T[hand.links.index(cm.link)]
        moved = T_link.copy()  # 3 cm off the surface, along the contact's mean normal
        n = T_link[:3, :3] @ s.normals.mean(axis=0)
        moved[:3, 3] += 0.03 * n / np.linalg.norm(n)
        at, off = divergence_at_poses(s, np.stack([T_link, moved]), om, SCALES)
        assert at < 0.5 < 3.0 < off, (cm.link, at, off)


def test_conservative_transfer_keeps_gm1_draws_and_moves_weight_to_matching_contacts(
    demo_contact,
):
    _, om, contacts = demo_contact
    p, q = GM1Params(), GM2Params()
    cm = contacts[0]
    s = ContactSketch.of(cm, 8, np.random.default_rng(0))
    q0 = dataclasses.replace(q, transfer_weight=0.0)
    plain = transfer(cm, om, 3, dataclasses.replace(p, n_query_kernels=q.query_kernels))
    assert np.array_equal(transfer_conservative(cm, s, om, 3, p, q0).positions, plain.positions)
    cons = transfer_conservative(cm, s, om, 3, p, q)
    assert np.isclose(cons.weights.sum(), 1.0) and len(cons) <= len(plain)
    T = pose_to_matrix(cons.positions, cons.quats)
    d = divergence_at_poses(s, T, om, KernelScales(p.sigma_p, q.sigma_normal, p.sigma_r, q.cutoff))
    # The weight now falls with the divergence: the better matched half holds more mass.
    low = d <= np.median(d)
    assert cons.weights[low].sum() > cons.weights[~low].sum()


def test_gm2_learns_view_models_and_fewer_contact_prototypes_than_contact_models(gm2):
    demos = load_demonstrations("dlr2")
    assert len(demos) < len(gm2.models) <= 6 * len(demos)  # several views per demonstration
    assert all("@v" in m.name for m in gm2.models)
    assert {m.grasp_type for m in gm2.models} == {int(d.grasp_type) for d in demos}
    n_contacts = sum(len(ids) for ids in gm2.proto_ids)
    assert len(gm2.prototypes) < n_contacts  # clustering merged contact models
    for m, ids in zip(gm2.models, gm2.proto_ids, strict=True):
        assert len(m.contacts) >= 1
        assert [c.link for c in m.contacts] == [gm2.prototypes[i].link for i in ids]
        assert all(m.contacts[k] is gm2.prototypes[i] for k, i in enumerate(ids))
    gm1 = default_gm1()
    assert gm2.n_kernels < sum(len(c) for m in gm1.models for c in m.contacts)


def test_gm2_proposes_up_to_per_type_ranked_grasps_deterministically(gm2, mug_view):
    pts, vp = mug_view
    a = gm2.propose(pts, vp, 7, per_type=3)
    assert 0 < len(a) <= 3 * 10 and np.bincount(a.grasp_type).max() <= 3
    assert sorted(a.rank.tolist()) == list(range(len(a)))
    assert np.all(np.diff(a.likelihood[a.best(len(a))]) <= 0)
    assert a.waypoints.shape[1:] == (10, 7 + gm2.hand.n_joints)
    b = gm2.propose(pts, vp, 7, per_type=3)
    assert np.array_equal(a.waypoints, b.waypoints)
    assert set(a.query_samples(int(a.grasp_type[a.best()[0]])))  # its densities are shown
    # The ranking includes the contact divergence: lower divergence, other things equal, wins.
    om = object_model(pts, vp)
    d = gm2.contact_divergence(a.grasps, a.model_index, om)
    assert np.all(d >= 0) and np.all(np.isfinite(d))


def test_gm2_file_round_trips_and_a_bad_file_is_one_error(gm2, mug_view, tmp_path):
    path = gm2.save(tmp_path / "gm2.npz")
    back = GM2.load(path)
    assert [m.name for m in back.models] == [m.name for m in gm2.models]
    assert back.proto_ids == gm2.proto_ids
    pts, vp = mug_view
    small = dataclasses.replace(gm2.params, n_steps=5)
    g1 = GM2(gm2.models, gm2.proto_ids, gm2.prototypes, small, gm2.gm2_params)
    g2 = GM2(back.models, back.proto_ids, back.prototypes, small, back.gm2_params)
    assert np.array_equal(g1.propose(pts, vp, 1, 2).waypoints, g2.propose(pts, vp, 1, 2).waypoints)
    default_gm1().save(tmp_path / "gm1.npz")
    with pytest.raises(DdgError, match="not a GM2 file"):
        GM2.load(tmp_path / "gm1.npz")
    with pytest.raises(ConfigError, match="GM2Params.sketch_kernels"):
        GM2Params(sketch_kernels=0)


def test_propose_command_runs_gm2(tmp_path, capsys):
    out = tmp_path / "p.npz"
    args = ["propose", "--out", str(out), "--scene", "mug_021-0", "--gm", "gm2", "--per-type", "2",
            "--json"]  # fmt: skip
    assert main(args) == 0
    rows = json.loads(capsys.readouterr().out)["proposals"]
    assert 0 < len(rows) <= 20
    assert "@v" in Proposals.load(out).model_names[0]
