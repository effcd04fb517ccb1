"""Streaming training samples from a store: every pair once, bounded, interleaved, seeded,
balanced as the in-memory sampler, equal to the in-memory samples; training on a stream."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from ddg.cli import main
from ddg.data import Dataset, DatasetWriter
from ddg.data._synthetic import synthetic_scene
from ddg.em import (
    EMG,
    EMConfig,
    EMGConfig,
    SamplingPolicy,
    StoreStream,
    emg_samples,
    emg_stream,
    load_checkpoint,
    train_em,
    train_emg,
)
from ddg.em._store_source import store_source
from ddg.em._stream import interleave
from ddg.errors import ConfigError, DatasetError
from ddg.hands import load_hand

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
ONE_SCENE = "scene_id = 'can_017-0'"
N_VIEWS = 4


def _write(root: Path, scenes: range, clouds: bool = True) -> None:
    with DatasetWriter(root, orphan_age_s=0) as w:
        for i in scenes:
            kw = synthetic_scene(i, n_grasps=30, n_views=N_VIEWS, seed=3, recordings=False)
            rng = np.random.default_rng(i)
            cl = [rng.normal(0, 0.03, (150, 3)) + [0, 0, 0.05] for _ in kw["views"]]
            w.write_scene(**kw, gm="GM2" if i >= 4 else "GM1", clouds=cl if clouds else None)


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    """Six one-scene shards (4 GM1, 2 GM2), 30 grasps and 4 views each, with clouds."""
    root = tmp_path_factory.mktemp("stream") / "store"
    _write(root, range(6))
    return root


@pytest.fixture(scope="module")
def scene_ids(store) -> list[str]:
    with Dataset.open(store) as ds:
        return ds.scenes(columns=["scene_id"], order_by="scene_index").column(0).to_pylist()


def _keys(stream, plan, batch_size=16, rng=None, **kw) -> list[tuple[int, int]]:
    out = []
    for b in stream.batches(plan, batch_size, rng, **kw):
        assert len(b) <= batch_size and b.rows.shape[0] == len(b) == len(b.grasp_id)
        out += list(zip(b.grasp_id.tolist(), b.view_id.tolist(), strict=True))
    return out


def test_interleave_yields_every_position_once_holding_at_most_open_blocks():
    rng = np.random.default_rng(0)
    sizes = rng.integers(0, 30, 50)
    seen, batches, size, open_now, peak = [], [], 0, set(), 0
    for blocks, pos, closed, end in interleave(sizes, rng.permutation(50), 5, 16, rng):
        open_now |= set(blocks.tolist())
        peak = max(peak, len(open_now))
        open_now -= set(closed)
        seen += list(zip(blocks.tolist(), pos.tolist(), strict=True))
        size += len(blocks)
        if end:
            batches.append(size)
            size = 0
    assert sorted(seen) == [(b, p) for b in range(50) for p in range(sizes[b])]
    assert peak <= 5 and not open_now
    assert batches[:-1] == [16] * (len(batches) - 1) and 0 < batches[-1] <= 16


def test_interleave_without_rng_reads_the_blocks_in_order():
    sizes, order = np.array([3, 0, 2, 4]), np.array([3, 0, 2, 1])
    seen = [(b, p) for bl, ps, _, _ in interleave(sizes, order, 2, 4, None)
            for b, p in zip(bl.tolist(), ps.tolist(), strict=True)]  # fmt: skip
    assert seen == [(3, 0), (3, 1), (3, 2), (3, 3), (0, 0), (0, 1), (0, 2), (2, 0), (2, 1)]


@pytest.mark.parametrize("views", ["paired", "all"])
def test_stream_yields_every_drawn_pair_once_per_epoch_within_its_bound(store, views):
    stream = StoreStream(store, views=views, open_blocks=3)
    policy = SamplingPolicy()
    plan = stream.plan(policy, np.random.default_rng(5))
    got = Counter(_keys(stream, plan, 16, np.random.default_rng(1)))
    occ = policy.train_indices(stream.tags, np.random.default_rng(5))  # the same draw
    gid = stream.grasp_ids[occ]
    with Dataset.open(store) as ds:
        stored = ds.grasps(columns=["grasp_id", "view_id"]).to_pydict()
    view_of = dict(zip(stored["grasp_id"], stored["view_id"], strict=True))
    if views == "paired":
        want = Counter((int(g), view_of[int(g)]) for g in gid)
    else:
        want = Counter((int(g), v) for g in gid for v in range(N_VIEWS))
    assert got == want and sum(got.values()) == plan.n_pairs
    assert 0 < stream.peak_open_blocks <= 3


def test_two_shards_interleave_instead_of_one_after_the_other(store, scene_ids):
    a, b = scene_ids[:2]
    stream = StoreStream(store, f"scene_id IN ('{a}', '{b}')", views="all", open_blocks=4)
    with Dataset.open(store) as ds:
        shards = ds.scenes(f"scene_id IN ('{a}', '{b}')", columns=["array_shard"])
    assert len(set(shards.column(0).to_pylist())) == 2
    plan = stream.plan(SamplingPolicy(balance="none"), np.random.default_rng(0))
    scene = [g >> 20 for g, _ in _keys(stream, plan, 8, np.random.default_rng(0))]
    switches = sum(x != y for x, y in zip(scene[:-1], scene[1:], strict=True))
    assert switches >= len(scene) // 5  # shard after shard would switch once
    assert len(set(scene[: len(scene) // 10])) == 2


def test_a_seed_reproduces_the_order_and_another_seed_changes_it(store):
    stream = StoreStream(store, views="paired", open_blocks=4)
    policy = SamplingPolicy()

    def epoch(seed):
        rng = np.random.default_rng(seed)
        plan = stream.plan(policy, rng)
        out = list(stream.batches(plan, 16, rng))
        keys = [k for b in out for k in zip(b.grasp_id.tolist(), b.view_id.tolist(), strict=True)]
        return keys, out

    k1, b1 = epoch(7)
    k2, b2 = epoch(7)
    assert k1 == k2
    assert all(torch.equal(x.rows, y.rows) and torch.equal(x.shared, y.shared)
               for x, y in zip(b1, b2, strict=True))  # fmt: skip
    assert epoch(8)[0] != k1


@pytest.mark.parametrize("views", ["paired", "all"])
def test_class_proportions_match_the_in_memory_sampler(store, views):
    legacy = store_source(store, views=views)
    stream = StoreStream(store, views=views)
    policy = SamplingPolicy()  # the paper's: gm1 under-sampled with 10 % collided, gm2 over
    rows = policy.train_indices(legacy.tags, np.random.default_rng(0))
    want = Counter(zip(legacy.tags.gm[rows], legacy.tags.outcome[rows], strict=True))
    plan = stream.plan(policy, np.random.default_rng(0))
    tags = stream.tags
    g = plan.members[np.concatenate([np.arange(a, z) for a, z in zip(plan.lo, plan.hi,
                                                                     strict=True)])]  # fmt: skip
    got = Counter(zip(tags.gm[g], tags.outcome[g], strict=True))
    assert got[("gm2", "collided")] == 0 and got[("gm1", "collided")] > 0
    for gm in ("gm1", "gm2"):
        assert got[(gm, "success")] == want[(gm, "success")]
        fails = [c[(gm, "failure")] + c[(gm, "collided")] for c in (got, want)]
        assert fails[0] == fails[1]
        # the collided share is rounded per grasp here, per pair in memory
        assert abs(got[(gm, "collided")] - want[(gm, "collided")]) <= (N_VIEWS if views == "all"
                                                                        else 0)  # fmt: skip


@pytest.mark.parametrize("views", ["paired", "all"])
def test_streamed_samples_equal_the_in_memory_samples(views):
    legacy = store_source(DEMO, ONE_SCENE, views=views)
    stream = StoreStream(DEMO, ONE_SCENE, views=views, open_blocks=5)
    with Dataset.open(DEMO) as ds:
        a = ds.scene_arrays("can_017-0")
    slot = {int(v.view_id): k for k, v in enumerate(a["views"])}
    gids = np.sort(a["grasp_ids"])
    n = len(gids)
    plan = stream.plan(train=False)
    seen = 0
    for b in stream.batches(plan, 64, np.random.default_rng(0)):
        i = np.searchsorted(gids, b.grasp_id)
        if views == "all":
            i = np.asarray([slot[int(v)] for v in b.view_id]) * n + i
        else:  # the stored pairing: the legacy image row is the stored view's
            assert [slot[int(v)] for v in b.view_id] == legacy.image_index[i].tolist()
        torch.testing.assert_close(b.rows, legacy.grasps[i], rtol=0, atol=1e-5)
        torch.testing.assert_close(b.shared, legacy.images[legacy.image_index[i]], rtol=0, atol=0)
        assert torch.equal(b.label, legacy.labels[i])
        seen += len(b)
    assert seen == len(legacy) == len(stream)


def test_a_compacted_store_streams_the_same_samples(store, tmp_path):
    import shutil

    from ddg.data import compact

    merged = tmp_path / "merged"
    shutil.copytree(store, merged)
    out = compact(merged, prune_older_than=0)
    assert out["arrays_after"] < out["arrays_before"]  # the scenes now share array groups
    a, b = StoreStream(store, views="all"), StoreStream(merged, views="all")
    for x, y in zip(a.batches(a.plan(train=False), 50), b.batches(b.plan(train=False), 50),
                    strict=True):  # fmt: skip
        assert np.array_equal(x.grasp_id, y.grasp_id) and np.array_equal(x.view_id, y.view_id)
        assert torch.equal(x.rows, y.rows) and torch.equal(x.shared, y.shared)


def test_emg_stream_pairs_each_grasp_with_the_views_emg_samples_chose():
    torch.manual_seed(0)
    model = EMG(EMGConfig.for_hand(load_hand("dlr2"))).eval()
    legacy = emg_samples(model, DEMO, ONE_SCENE, "all", max_views=3, progress=False)
    stream = emg_stream(model, DEMO, ONE_SCENE, "all", max_views=3)
    assert len(stream) == len(legacy) == 300
    feats: dict[int, list] = {}
    views: set[int] = set()
    for b in stream.batches(stream.plan(train=False), 128):
        for g, v, f in zip(b.grasp_id.tolist(), b.view_id.tolist(), b.rows, strict=True):
            feats.setdefault(g, []).append(f)
            views.add(v)
    assert len(views) == 3 and sorted(feats) == sorted(set(legacy.grasp_id.tolist()))
    for g, fs in feats.items():  # the same three pairs: a one-to-one match of feature rows
        old = torch.from_numpy(legacy.features[legacy.grasp_id == g].astype(np.float32))
        d = (torch.stack(fs)[:, None] - old[None]).abs().amax(-1)
        assert sorted(d.argmin(1).tolist()) == [0, 1, 2] and float(d.amin(1).max()) < 5e-3


def test_ranks_split_an_epoch_into_equal_disjoint_shares(store):
    stream = StoreStream(store, views="paired", open_blocks=4)
    plan = stream.plan(SamplingPolicy(), np.random.default_rng(2))
    shares = [_keys(stream, plan, 10, np.random.default_rng(r), rank=r, world=2) for r in (0, 1)]
    assert len(shares[0]) == len(shares[1]) == plan.rank_pairs(0, 2)
    everything = Counter(_keys(stream, plan, 10, None))
    assert not Counter(shares[0]) - everything and not Counter(shares[1]) - everything
    assert sum((Counter(shares[0]) + Counter(shares[1])).values()) <= plan.n_pairs


def test_train_em_on_a_stream_is_deterministic(store, scene_ids):
    where_t, where_v = f"scene_id = '{scene_ids[0]}'", f"scene_id = '{scene_ids[1]}'"
    config = EMConfig.for_hand(load_hand("dlr2"), arch="em1", preset="lite")

    def run():
        train = StoreStream(store, where_t, views="all", open_blocks=4)
        val = StoreStream(store, where_v)
        return train_em(config, train, val, epochs=1, batch_size=64, progress=False, seed=3)

    r1, r2 = run(), run()
    assert r1.history[0].n_train == r2.history[0].n_train > 0
    assert r1.history[0].train_loss == r2.history[0].train_loss
    assert r1.history[0].val_loss == r2.history[0].val_loss
    assert r1.config.norm.image_std == r2.config.norm.image_std
    assert all(s > 0 for s in r1.config.norm.image_std)


def test_train_emg_on_a_stream_trains_the_head(store, scene_ids):
    torch.manual_seed(0)
    model = EMG(EMGConfig.for_hand(load_hand("dlr2")))
    where = " OR ".join(f"scene_id = '{s}'" for s in scene_ids[:3])
    train = emg_stream(model, store, where, "all", max_views=2, open_blocks=4)
    val = emg_stream(model, store, f"scene_id = '{scene_ids[3]}'", "paired")
    result = train_emg(model, train, val, epochs=2, batch_size=32, progress=False)
    assert [r["epoch"] for r in result.history] == [1, 2]
    assert all(np.isfinite(r["val_loss_balanced"]) for r in result.history)


def test_stream_inputs_are_refused_with_one_clear_error(store, tmp_path):
    with pytest.raises(ConfigError, match="unknown view pairing 'some'; known: paired, all"):
        StoreStream(store, views="some")
    with pytest.raises(ConfigError, match="max_views must be >= 1 or None .*got 0"):
        StoreStream(store, views="all", max_views=0)
    with pytest.raises(ConfigError, match="open_blocks must be >= 1; got 0"):
        StoreStream(store, open_blocks=0)
    with pytest.raises(DatasetError, match="no grasps match \"class = 'dustpan'\""):
        StoreStream(store, "class = 'dustpan'")
    with pytest.raises(ConfigError, match="a training plan needs rng"):
        StoreStream(store).plan()
    bare = tmp_path / "bare"
    _write(bare, range(1), clouds=False)
    model = EMG(EMGConfig.for_hand(load_hand("dlr2")))
    with pytest.raises(DatasetError, match="has no stored clouds; EM-G needs them"):
        emg_stream(model, bare, None)


def test_train_em_stream_flag_writes_a_checkpoint(store, scene_ids, tmp_path, capsys):
    out = tmp_path / "em1.safetensors"
    argv = ["train-em", "--data", str(store), "--out", str(out), "--stream",
            "--train-where", f"scene_id = '{scene_ids[0]}'", "--val-where",
            f"scene_id = '{scene_ids[1]}'", "--epochs", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["train"]["stream"] is True
    assert summary["train"]["rows"] == summary["val"]["rows"] == 30
    _, config, _ = load_checkpoint(out, hand="dlr2", arch="em1")
    assert config.norm.grasp_mean is not None
