"""ddg.em checkpoints and the cached ranker."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from ddg.em import ARCHS, EMConfig, EMRanker, build_model, load_checkpoint, save_checkpoint
from ddg.errors import ConfigError, DdgError, HandError

torch.set_num_threads(1)


@pytest.fixture(scope="module", params=ARCHS)
def lite_model(request):
    return build_model(EMConfig(arch=request.param, preset="lite"), seed=1).eval()


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path, lite_model):
    p = save_checkpoint(
        tmp_path / "em", lite_model, meta={"index_hash": "abc", "metrics": {"acc": 0.5}}
    )
    m2, cfg, side = load_checkpoint(p, hand="dlr2", arch=lite_model.config.arch)
    x, g = torch.rand(2, 3, 224, 224), torch.rand(2, 280)
    with torch.no_grad():
        assert torch.equal(lite_model(x, g), m2(x, g))
    assert cfg == lite_model.config and side["index_hash"] == "abc"
    assert side["metrics"] == {"acc": 0.5} and len(side["weights_sha256"]) == 64


@pytest.fixture
def saved(tmp_path):
    m = build_model(EMConfig(arch="em1", preset="lite"))
    return save_checkpoint(tmp_path / "em1.safetensors", m)


def test_tampered_weights_are_refused(saved):
    data = bytearray(saved.read_bytes())
    data[-5] ^= 0xFF
    saved.write_bytes(bytes(data))
    with pytest.raises(DdgError, match="modified"):
        load_checkpoint(saved)


def test_extra_tensor_is_refused_even_with_matching_hash(saved):
    from safetensors.torch import load_file, save_file

    from ddg.em._checkpoint import _sha256, sidecar_path

    state = load_file(str(saved))
    state["extra.weight"] = torch.zeros(2)
    save_file(state, str(saved))
    side = json.loads(sidecar_path(saved).read_text())
    side["weights_sha256"] = _sha256(saved)
    sidecar_path(saved).write_text(json.dumps(side))
    with pytest.raises(DdgError, match="extra"):
        load_checkpoint(saved)


def test_checkpoint_for_another_hand_or_arch_is_refused(saved):
    with pytest.raises(HandError, match="trained for hand 'dlr2', not 'shadow'"):
        load_checkpoint(saved, hand="shadow")
    with pytest.raises(ConfigError, match="em1 model, not the requested em3"):
        load_checkpoint(saved, arch="em3")


def test_cached_ranker_scores_equal_full_forward(lite_model):
    rng = np.random.default_rng(0)
    image = rng.random((224, 224, 3), dtype=np.float32)
    g = rng.normal(size=(37, 280)).astype(np.float32)
    ranker = EMRanker(lite_model, batch_size=8)
    cached = ranker.score(image, g)
    x = torch.from_numpy(image).permute(2, 0, 1)[None].expand(37, -1, -1, -1)
    with torch.no_grad():
        full = lite_model.success_probability(x, torch.from_numpy(g)).numpy()
    assert cached.shape == (37,)
    np.testing.assert_allclose(cached, full, atol=1e-5)


def test_ranker_accepts_waypoints_with_types_and_ranks():
    m = build_model(EMConfig(arch="em1", preset="lite")).eval()
    rng = np.random.default_rng(0)
    image = rng.random((224, 224, 3), dtype=np.float32)
    w = rng.normal(size=(5, 10, 27))
    ranker = EMRanker(m)
    f = ranker.image_features(image)
    s = ranker.score(f, w, np.arange(5))
    order, s2 = ranker.rank(image, w, np.arange(5))
    np.testing.assert_allclose(s, s2)
    assert s[order[0]] == s.max()
    with pytest.raises(ConfigError, match="grasp_types"):
        ranker.score(f, w)


def test_local_backbone_weights_load_and_wrong_widths_are_refused(tmp_path):
    src = build_model(EMConfig(arch="em3", preset="lite"), seed=5)
    state = {f"features.{k}": v for k, v in src.features.state_dict().items()}
    torch.save(state, tmp_path / "vgg16.pth")
    m = build_model(EMConfig(arch="em3", preset="lite"), backbone_weights=tmp_path / "vgg16.pth")
    own = m.features.state_dict()
    assert all(torch.equal(own[k[len("features.") :]], v) for k, v in state.items())
    with pytest.raises(ConfigError, match="preset 'paper'"):
        build_model(
            EMConfig(arch="em3", preset="lite", width_div=4),
            backbone_weights=tmp_path / "vgg16.pth",
        )
