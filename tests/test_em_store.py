"""Training an EM from a store: samples as stored, the train-em command, the checkpoint."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ddg.cli import main
from ddg.data import Dataset
from ddg.em import EMRanker, load_checkpoint
from ddg.em._store_source import index_hash, store_source
from ddg.errors import DatasetError

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
ONE_SCENE = "scene_id = 'can_017-0'"


def test_store_source_pairs_each_grasp_with_its_stored_view():
    src = store_source(DEMO, ONE_SCENE)
    with Dataset.open(DEMO) as ds:
        rows = ds.grasps(where=ONE_SCENE, columns=["outcome", "view_id"], order_by="grasp_id")
        n_views = len(ds.scene_arrays("can_017-0")["views"])
    assert len(src) == rows.num_rows == 100
    assert src.images.shape == (n_views, 3, 224, 224)
    expected = (np.asarray(rows.column("outcome").to_pylist()) == "success").astype(int)
    np.testing.assert_array_equal(src.tags.label, expected)
    assert set(src.tags.gm) == {"gm1"}
    # Grasps sharing a view share its image row; different views give different rows.
    views = np.asarray(rows.column("view_id").to_pylist())
    for v in np.unique(views)[:3]:
        assert len(set(src.image_index[views == v])) == 1


def test_all_view_pairing_gives_every_grasp_in_every_view_frame():
    paired = store_source(DEMO, ONE_SCENE)
    every = store_source(DEMO, ONE_SCENE, views="all")
    n_views = len(paired.images)
    assert len(every) == n_views * len(paired)
    assert np.bincount(every.image_index).tolist() == [len(paired)] * n_views
    np.testing.assert_array_equal(np.sort(every.tags.label), np.sort(np.tile(paired.tags.label,
                                                                             n_views)))  # fmt: skip
    # the stored pairing is among the pairs: the same view row gives the same camera-frame vector
    found = 0
    for i in range(len(paired)):
        rows = np.flatnonzero(every.image_index == paired.image_index[i])
        d = (every.grasps[rows] - paired.grasps[i]).abs().max(dim=1).values.min()
        found += bool(d < 1e-4)
    assert found == len(paired)
    # a grasp seen from two views differs in its camera-frame numbers
    assert not np.allclose(every.grasps[0].numpy(), every.grasps[len(paired)].numpy())


def test_an_unknown_view_pairing_is_refused():
    from ddg.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown view pairing 'some'; known: paired, all"):
        store_source(DEMO, ONE_SCENE, views="some")


def test_store_source_with_no_rows_is_one_clear_error():
    with pytest.raises(DatasetError, match="no grasps match"):
        store_source(DEMO, "class = 'dustpan'")


def test_index_hash_changes_with_the_rows():
    assert index_hash(DEMO, ONE_SCENE) == index_hash(DEMO, ONE_SCENE)
    assert index_hash(DEMO, ONE_SCENE) != index_hash(DEMO, "scene_id = 'mug_021-0'")


def test_train_em_writes_a_checkpoint_that_ranks(tmp_path, capsys):
    out = tmp_path / "em1.safetensors"
    argv = ["train-em", "--data", str(DEMO), "--out", str(out), "--train-where", ONE_SCENE,
            "--val-where", "scene_id = 'mug_021-0'", "--epochs", "1", "--batch-size", "50",
            "--json"]  # fmt: skip
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["train"]["rows"] == 100 and summary["val"]["rows"] == 100
    model, config, sidecar = load_checkpoint(out, hand="dlr2", arch="em1")
    assert sidecar["index_hash"] == index_hash(DEMO, ONE_SCENE)
    src = store_source(DEMO, ONE_SCENE)
    image = src.images[0].numpy().transpose(1, 2, 0)
    scores = EMRanker(model, config).score(image, src.grasps[:5].numpy())
    assert scores.shape == (5,) and np.all((scores >= 0) & (scores <= 1))


def test_train_em_keeps_a_pre_trained_em3_trunk_frozen_when_asked(tmp_path, capsys):
    from safetensors.torch import load_file

    trunk = Path(__file__).resolve().parents[1] / "ddg/em/checkpoints/trunks/vgg16_lite.safetensors"
    out = tmp_path / "em3.safetensors"
    argv = ["train-em", "--data", str(DEMO), "--out", str(out), "--arch", "em3",
            "--train-where", ONE_SCENE, "--val-where", "scene_id = 'mug_021-0'", "--epochs", "1",
            "--batch-size", "50", "--backbone-weights", str(trunk), "--frozen-image-layers", "13",
            "--json"]  # fmt: skip
    assert main(argv) == 0
    json.loads(capsys.readouterr().out)
    model, config, _ = load_checkpoint(out, hand="dlr2", arch="em3")
    assert config.frozen_image_layers == 13
    pre = load_file(str(trunk))
    convs = [k for k in pre if k.startswith("features.") and k.endswith(".weight")]
    assert len(convs) == 13
    state = model.state_dict()
    for k in convs:  # every conv layer of the trunk as loaded, untouched by the epoch
        assert np.array_equal(state[k].numpy(), pre[k].numpy()), k
    bad = ["train-em", "--data", str(DEMO), "--out", str(out), "--frozen-image-layers", "14"]
    assert main(bad) != 0
    assert "frozen_image_layers 14 must be in [0, 13]" in capsys.readouterr().err
