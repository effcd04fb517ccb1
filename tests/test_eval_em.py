"""ddg eval-em: confusion counts, GM order against EM order, curves, and scores in the index."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ddg.cli import main
from ddg.data import Dataset
from ddg.data._scores import write_scores
from ddg.errors import ConfigError, DatasetError
from ddg.eval import classification, em_evaluation, plot_success_vs_rank

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"
TWO_SCENES = "scene_id IN ('can_017-0', 'mug_021-0')"


def test_classification_counts_and_rates():
    score = np.array([0.9, 0.8, 0.2, 0.1, 0.6, 0.4])
    success = np.array([1, 0, 0, 1, 1, 0], bool)
    c = classification(score, success)
    assert (c["tp"], c["fp"], c["tn"], c["fn"]) == (2, 1, 2, 1)
    assert c["accuracy"] == pytest.approx(4 / 6)
    assert c["sensitivity"] == pytest.approx(2 / 3) and c["specificity"] == pytest.approx(2 / 3)
    assert c["f1"] == pytest.approx(4 / 6)
    # successes 0.9, 0.6, 0.1 against failures 0.8, 0.4, 0.2: 5 of the 9 pairs ordered right
    assert c["roc_auc"] == pytest.approx(5 / 9)
    assert np.isnan(classification(score, np.ones(6, bool))["roc_auc"])


class _TableScorer:
    """Scores each trajectory by a lookup table keyed by its bytes (an oracle or its opposite)."""

    def __init__(self, table):
        self.table = table

    def image_features(self, image):
        assert image.shape == (224, 224, 3)
        return None

    def score(self, features, traj, types):
        return np.array([self.table[t.tobytes()] for t in np.asarray(traj)])


def _oracle(where, invert=False):
    table = {}
    with Dataset.open(DEMO) as ds:
        rows = ds.grasps(where=where, columns=["grasp_id", "scene_id", "outcome"]).to_pydict()
        for s in set(rows["scene_id"]):
            a = ds.scene_arrays(s)
            triples = zip(rows["grasp_id"], rows["scene_id"], rows["outcome"], strict=True)
            ok = {g: o == "success" for g, sc, o in triples if sc == s}
            for g, t in zip(a["grasp_ids"], a["traj_cam"], strict=True):
                if int(g) in ok:
                    table[t.tobytes()] = float(ok[int(g)] != invert)
    return _TableScorer(table)


def test_an_oracle_em_picks_the_optimal_top_grasp_and_its_inverse_never_succeeds(tmp_path):
    best = em_evaluation(DEMO, _oracle(TWO_SCENES), TWO_SCENES, k_max=10, progress=False)
    worst = em_evaluation(DEMO, _oracle(TWO_SCENES, True), TWO_SCENES, k_max=10, progress=False)
    s = best.summary
    assert s["grasps"] == 200 and s["scenes"] == 2
    c = s["classification"]
    assert c["fp"] == c["fn"] == 0 and c["accuracy"] == 1.0
    top = s["top_grasp"]
    assert top["em_successes"] == top["optimal_successes"] == 2  # both scenes have a success
    assert worst.summary["top_grasp"]["em_successes"] == 0
    assert worst.summary["classification"]["accuracy"] == 0.0
    # GM order does not depend on the EM.
    assert top["gm_successes"] == worst.summary["top_grasp"]["gm_successes"]
    np.testing.assert_allclose(
        s["curves"]["EM"]["precision_at_k"], s["curves"]["optimal"]["precision_at_k"]
    )
    png = plot_success_vs_rank(best, tmp_path / "curves.png")
    assert png.stat().st_size > 10_000


def test_eval_em_command_reports_and_writes_scores_into_the_index(tmp_path, capsys):
    store = tmp_path / "demo"
    shutil.copytree(DEMO, store)
    ckpt = tmp_path / "em1.safetensors"
    before = _em1(store)
    assert main(["train-em", "--data", str(store), "--out", str(ckpt), "--train-where",
                 "scene_id = 'can_017-0'", "--val-where", "scene_id = 'mug_021-0'",
                 "--epochs", "1", "--batch-size", "50", "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    png = tmp_path / "rank.png"
    argv = ["eval-em", "--data", str(store), "--em", str(ckpt), "--where", TWO_SCENES,
            "--png", str(png), "--write-scores", "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    c = report["classification"]
    assert c["tp"] + c["fp"] + c["tn"] + c["fn"] == 200
    assert report["scores_written"] == {"column": "em1", "rows": 200}
    assert png.is_file() and len(report["curves"]["GM"]["success_at_rank"]) == 20
    with Dataset.open(store) as ds:
        assert ds.count(f"{TWO_SCENES} AND em1 IS NOT NULL") == 200
        chosen = set(ds.grasps(where=TWO_SCENES, columns=["grasp_id"]).column(0).to_pylist())
    after = _em1(store)
    assert after.keys() == before.keys()
    others = [g for g in after if g not in chosen]
    assert others and all(np.array_equal(after[g], before[g], equal_nan=True) for g in others)
    assert any(not np.array_equal(after[g], before[g], equal_nan=True) for g in chosen)
    # The text form names the figures a reader looks for.
    assert main(["eval-em", "--data", str(store), "--em", str(ckpt), "--where", TWO_SCENES]) == 0
    out = capsys.readouterr().out
    assert "TP" in out and "Fisher exact p" in out


def _em1(store) -> dict:
    """grasp id -> stored em1 score (NaN where none)."""
    with Dataset.open(store) as ds:
        t = ds.grasps(columns=["grasp_id", "em1"]).to_pydict()
    return {g: np.float64(np.nan if v is None else v) for g, v in zip(t["grasp_id"], t["em1"],
                                                                      strict=True)}  # fmt: skip


def test_write_scores_with_unknown_ids_writes_nothing(tmp_path):
    store = tmp_path / "demo"
    shutil.copytree(DEMO, store)
    before = {p: p.read_bytes() for p in (store / "index").rglob("*.parquet")}
    with Dataset.open(store) as ds:
        ids = np.asarray(ds.grasps(columns=["grasp_id"], limit=3).column("grasp_id").to_pylist())
    with pytest.raises(DatasetError, match="not in the store"):
        write_scores(store, "em2", np.r_[ids, 12345], np.full(4, 0.5))
    with pytest.raises(ConfigError, match="em1, em2, em3"):
        write_scores(store, "likelihood", ids, np.full(3, 0.5))
    assert {p: p.read_bytes() for p in (store / "index").rglob("*.parquet")} == before
