"""ddg eval-gea: McNemar and dominance on hand-checked tables, the results table, and a tiny
end-to-end run (V1 + the shipped EM on two test cases) that resumes and refuses other settings."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from ddg.cli import main
from ddg.em import SHIPPED_DIR
from ddg.errors import ConfigError
from ddg.eval import (
    GEAConfig,
    MeanScorer,
    Variant,
    dominance_edges,
    em_variant,
    ensemble_variant,
    gea_evaluation,
    gm_variant,
    mcnemar_p,
    on_gm,
    pairwise_tests,
    tune_variant,
    variant_rows,
)
from ddg.eval._gea_stats import transitive_reduction

EM = SHIPPED_DIR / "em1_lite.safetensors"
TINY = ["--n-cases", "2", "--full-cases", "1", "--per-type", "1"]  # 10 candidates per case


@pytest.mark.parametrize(
    ("b", "c", "p"),
    [
        (0, 6, 0.03125),  # 2 · 0.5⁶
        (0, 5, 0.0625),
        (1, 5, 14 / 64),  # 2 · (C(6, 0) + C(6, 1)) / 2⁶
        (2, 10, 2 * (1 + 12 + 66) / 4096),  # 2 · P[Bin(12, ½) ≤ 2]
        (3, 3, 1.0),
        (0, 0, 1.0),
    ],
)
def test_mcnemar_exact_p_on_hand_checked_tables(b, c, p):
    assert mcnemar_p(b, c) == pytest.approx(p, rel=1e-12)
    assert mcnemar_p(c, b) == mcnemar_p(b, c)


def test_dominance_edges_only_where_mcnemar_p_is_below_005():
    # 12 cases. W beats L on 6 discordant cases (p = 0.031); M beats L on 5 (p = 0.0625).
    w = np.ones(12, bool)
    lose = np.r_[np.zeros(6, bool), np.ones(6, bool)]
    mid = np.r_[np.zeros(1, bool), np.ones(11, bool)]
    pairs = pairwise_tests(["W", "M", "L"], np.stack([w, mid, lose]))
    by = {(p["a"], p["b"]): p for p in pairs}
    assert by["W", "L"]["a_only"] == 6 and by["W", "L"]["b_only"] == 0
    assert by["W", "L"]["mcnemar_p"] == pytest.approx(0.03125)
    assert by["M", "L"]["mcnemar_p"] == pytest.approx(0.0625)
    assert dominance_edges(pairs) == [["W", "L"]]
    # The loser of a pair listed first is still the arrow's head.
    flipped = pairwise_tests(["L", "W"], np.stack([lose, w]))
    assert dominance_edges(flipped) == [["W", "L"]]


def test_transitive_reduction_drops_implied_arrows():
    edges = [["A", "B"], ["B", "C"], ["A", "C"], ["A", "D"]]
    assert transitive_reduction(edges) == [["A", "B"], ["B", "C"], ["A", "D"]]


def test_rows_give_success_rate_n_and_the_share_of_v1_failures_left():
    # 10 cases: V1 fails 4, V4 fails 1 (25 % of V1's failures), V12 fails 6 (150 %).
    v1 = np.r_[np.zeros(4, bool), np.ones(6, bool)]
    v4 = np.r_[np.zeros(1, bool), np.ones(9, bool)]
    v12 = np.r_[np.zeros(6, bool), np.ones(4, bool)]
    rows = variant_rows(["V1", "V4", "V12"], ["GM1", "GM1+EM1", "GA1"], np.stack([v1, v4, v12]))
    got = {r["name"]: r for r in rows}
    assert [got[k]["n"] for k in got] == [10, 10, 10]
    assert (got["V4"]["successes"], got["V4"]["failures"]) == (9, 1)
    assert got["V1"]["success_rate"] == pytest.approx(0.6)
    assert got["V1"]["failures_left"] == pytest.approx(1.0)
    assert got["V4"]["failures_left"] == pytest.approx(0.25)
    assert got["V12"]["failures_left"] == pytest.approx(1.5)
    # Without a V1 (or when V1 never fails) the share is undefined, not a division by zero.
    assert np.isnan(variant_rows(["V4"], ["x"], v4[None])[0]["failures_left"])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """``ddg eval-gea`` on 2 test cases, V1 and the shipped EM1 (V4), case 0 fully simulated."""
    out = tmp_path_factory.mktemp("gea") / "run"
    assert main(["eval-gea", "--out", str(out), "--em", f"V4={EM}", *TINY]) == 0
    return out


def test_tiny_run_writes_the_report_with_its_n(tiny_run):
    for name in ("report.md", "report.json", "dominance.png", "success_vs_rank.png"):
        assert (tiny_run / name).stat().st_size > 0, name
    s = json.loads((tiny_run / "report.json").read_text())
    assert s["n"] == 2 and s["full_cases"] == 1 and s["split"] == "test"
    rows = {r["name"]: r for r in s["variants"]}
    assert set(rows) == {"V1", "V4"}
    assert all(r["n"] == 2 and r["successes"] + r["failures"] == 2 for r in rows.values())
    # Case 0's candidates are all labelled: the EM has a confusion matrix on them, V1 an AUC.
    c = rows["V4"]["classification"]
    assert c["tp"] + c["fp"] + c["tn"] + c["fn"] == s["labelled_grasps"] == 10
    assert set(rows["V1"]["classification"]) == {"n", "roc_auc"}
    assert "n = 2 cases" in (tiny_run / "report.md").read_text()
    lines = [json.loads(x) for x in (tiny_run / "cases.jsonl").read_text().splitlines()]
    cases = [x for x in lines if "case" in x]
    assert [x["case"] for x in cases] == [0, 1]
    assert [x["full"] for x in cases] == [True, False]
    assert len(cases[0]["outcomes"]) == cases[0]["n_candidates"] == 10
    assert cases[0]["picks"]["V1"]["index"] == 0  # V1 takes GM1's top-ranked candidate


def test_a_rerun_skips_done_cases_and_other_variants_are_refused(tiny_run):
    cases = tiny_run / "cases.jsonl"
    before = cases.read_text()
    t0 = time.perf_counter()
    assert main(["eval-gea", "--out", str(tiny_run), "--em", f"V4={EM}", *TINY]) == 0
    assert time.perf_counter() - t0 < 10
    assert cases.read_text() == before
    assert json.loads((tiny_run / "report.json").read_text())["run"]["trials_this_run"] == 0
    config = GEAConfig(n_cases=2, full_cases=1, per_type=1)
    with pytest.raises(ConfigError, match="variants: recorded V1, V4, now V1"):
        gea_evaluation([gm_variant()], tiny_run, config, progress=False)
    with pytest.raises(ConfigError, match="full_cases: recorded 1, now 2"):
        gea_evaluation([gm_variant(), em_variant("V4", EM)], tiny_run,
                       GEAConfig(n_cases=2, full_cases=2, per_type=1), progress=False)  # fmt: skip


def test_a_line_cut_by_a_kill_is_dropped_on_resume(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    good = (run / "cases.jsonl").read_text()
    with open(run / "cases.jsonl", "a") as f:
        f.write('{"pos": 2, "scene": "bott')
    config = GEAConfig(n_cases=2, full_cases=1, per_type=1)
    gea_evaluation([gm_variant(), em_variant("V4", EM)], run, config, progress=False)
    assert (run / "cases.jsonl").read_text() == good


def test_an_oracle_that_knows_the_outcomes_does_at_least_as_well_as_v1(tiny_run, tmp_path):
    full = json.loads((tiny_run / "cases.jsonl").read_text().splitlines()[0])
    assert full["full"]
    y = np.array([o == "success" for o in full["outcomes"]], float)

    def oracle(case, props):
        assert case.case_id == full["case_id"]  # same scene, view and seed: same candidates
        return y

    def anti(case, props):
        return 1.0 - y

    variants = [gm_variant(), Variant("ORACLE", "knows the outcomes", oracle, is_em=False),
                Variant("ANTI", "picks a failure", anti, is_em=False)]  # fmt: skip
    config = GEAConfig(n_cases=1, full_cases=0, per_type=1)
    r = gea_evaluation(variants, tmp_path / "oracle", config, progress=False)
    rows = {x["name"]: x for x in r.summary["variants"]}
    assert r.summary["n"] == 1
    assert rows["ORACLE"]["successes"] >= rows["V1"]["successes"] >= rows["ANTI"]["successes"]
    # Each succeeds exactly when the case has a candidate with the outcome it looks for.
    assert rows["ORACLE"]["successes"] == int(y.any())
    assert rows["ANTI"]["successes"] == int(y.all())
    for name in ("ORACLE", "ANTI"):
        pick = r.records[0]["picks"][name]
        assert full["outcomes"][pick["index"]] == pick["outcome"]


def test_a_tuning_variant_simulates_the_tuned_top_grasp_of_its_em(tmp_path):
    from ddg.opt import GAConfig

    v4 = em_variant("V4", EM)
    v12 = tune_variant("GA1", v4, ga=GAConfig(method="ga1", iterations=5))
    assert (v12.name, v12.label) == ("V12", "GM1+EM1 (em1_lite) + GA1")
    config = GEAConfig(n_cases=1, full_cases=0, per_type=1)
    r = gea_evaluation([gm_variant(), v4, v12], tmp_path / "tuned", config, progress=False)
    picks = r.records[0]["picks"]
    assert picks["V12"]["index"] is None and picks["V12"]["start"] == picks["V4"]["index"]
    assert picks["V12"]["hash"] != picks["V4"]["hash"]  # a new grasp, simulated on its own
    assert picks["V12"]["outcome"] in ("success", "failure", "collided")
    row = {x["name"]: x for x in r.summary["variants"]}["V12"]
    assert row["tuned"] and row["classification"] is None  # the paper's "-"


def test_help_names_the_command(capsys):
    with pytest.raises(SystemExit) as e:
        main(["eval-gea", "--help"])
    assert e.value.code == 0
    assert "usage: ddg eval-gea" in capsys.readouterr().out


def test_bad_settings_are_one_config_error(tmp_path):
    with pytest.raises(ConfigError, match="split"):
        GEAConfig(split="train")
    assert main(["eval-gea", "--out", str(tmp_path / "x"), "--em", "V4"]) == 2
    assert main(["eval-gea", "--out", str(tmp_path / "x"), "--tune", "GA1"]) == 2
    assert not Path(tmp_path / "x" / "cases.jsonl").exists()


def test_an_ensemble_averages_probabilities_or_logits_of_its_members():
    a, b = np.array([0.9, 0.2, 0.5]), np.array([0.5, 0.2, 0.99])
    members = [lambda case, props, p=p: p for p in (a, b)]
    np.testing.assert_allclose(MeanScorer(members, "prob")(None, None), [0.7, 0.2, 0.745])
    logit = MeanScorer(members, "logit")(None, None)
    z = (np.log(a / (1 - a)) + np.log(b / (1 - b))) / 2
    np.testing.assert_allclose(logit, 1 / (1 + np.exp(-z)))
    assert logit[2] > 0.745 and logit[0] > 0.7  # a sure member weighs more under logits
    with pytest.raises(ConfigError, match="at least two"):
        MeanScorer(members[:1])
    with pytest.raises(ConfigError, match="combine"):
        MeanScorer(members, "median")


def test_an_ensemble_variant_of_the_shipped_ems_is_an_em_variant_that_cannot_be_tuned(tmp_path):
    emg = SHIPPED_DIR / "emg.safetensors"
    v = ensemble_variant("ENS", [EM, emg], combine="logit")
    assert v.is_em and v.label == "GM1+EM1 (em1_lite) & EMG (emg) (logit mean)"
    assert [m["checkpoint"] for m in v.identity["ensemble"]] == [EM.name, emg.name]
    reads = [s.view_input.__name__ for s in v.score.scorers]
    assert reads == ["case_em_image", "case_cloud_input"]  # each member reads its own input
    with pytest.raises(ConfigError, match="not an EM variant"):
        tune_variant("SA1", v)
    bad = ["eval-gea", "--out", str(tmp_path / "x"), "--em", f"ENS={EM}+"]
    assert main(bad) == 2
    assert main([*bad[:-1], f"ENS=logit:{EM}+{tmp_path / 'missing.safetensors'}"]) == 2
    assert not (tmp_path / "x" / "cases.jsonl").exists()


def test_v2_picks_gm2s_top_grasp_on_the_same_case_view(tmp_path, capsys):
    """The paper's V2: GM2 proposes on the case's own view; its top-ranked grasp is simulated
    and paired with V1 case by case; it has no EM metrics (its candidates are not GM1's)."""
    v2 = gm_variant("V2", "GM2", gm="gm2", per_type=1)
    v9 = on_gm(em_variant("V9", EM), "V9", "gm2", per_type=1)  # EM1 ranking GM2's proposals
    assert v9.label.startswith("GM2+") and v9.is_em
    config = GEAConfig(n_cases=1, full_cases=1, per_type=1)
    report = gea_evaluation([gm_variant(), v2, v9], tmp_path / "run", config, progress=False)
    rows = {r["name"]: r for r in report.summary["variants"]}
    assert rows["V2"]["n"] == rows["V1"]["n"] == rows["V9"]["n"] == 1
    assert rows["V2"]["classification"] is None and rows["V9"]["classification"] is None
    assert (
        report.records[0]["picks"]["V9"]["n_candidates"]
        == report.records[0]["picks"]["V2"]["n_candidates"]
    )  # the same GM2 proposals, ranked by the EM
    with pytest.raises(ConfigError, match="not an EM variant of GM1's candidates"):
        tune_variant("ga1", v9)
    (case,) = report.records
    pick = case["picks"]["V2"]
    assert pick["gm"] == "gm2" and pick["outcome"] in ("success", "failure", "collided")
    assert 1 <= pick["n_candidates"] <= 10  # one per grasp type
    ident = json.loads((tmp_path / "run" / "config.json").read_text())
    assert ident["variants"][1]["own_gm"].startswith("gm2-")
    with pytest.raises(ConfigError, match="variant V2 per_type: recorded 1, now 50"):
        gea_evaluation([gm_variant(), gm_variant("V2", "GM2", gm="gm2"), v9], tmp_path / "run",
                       config, progress=False)  # fmt: skip
    assert main(["eval-gea", "--out", str(tmp_path / "x"), "--gm2-em", f"V9={EM}"]) == 2
    assert "--gm2-em ranks GM2's proposals: give --gm2 too" in capsys.readouterr().err


def test_a_variant_whose_own_gm_proposes_nothing_fails_that_case(monkeypatch):
    """GM2 finding no grasp clear of the table on a case's view is V2's failure on that case
    (cause no_proposal); the case stays, so V1 and V2 remain paired."""
    from ddg.errors import SensingError
    from ddg.eval._gea import NO_PROPOSAL, _pick_outcomes, _prepare

    class Nothing:
        def propose(self, *args, **kwargs):
            raise SensingError("every one of the 9 grasps found touches the table")

    config = GEAConfig(n_cases=1, full_cases=0, per_type=1)
    ctx = {"config": config, "variants": [gm_variant(), gm_variant("V2", "GM2", gm="gm2")],
           "gm": None, "own_gms": {"gm2": Nothing()}}  # fmt: skip
    rec = _prepare(0, "mug_021-0", ctx)
    _pick_outcomes(rec, rec["sims"])
    assert rec["picks"]["V2"]["outcome"] == "failure"
    assert rec["picks"]["V2"]["cause"] == NO_PROPOSAL and "touches the table" in rec["picks"][
        "V2"]["why"]  # fmt: skip
    assert len(rec["sims"]) == 1 and rec["picks"]["V1"]["outcome"] in ("success", "failure",
                                                                        "collided")  # fmt: skip
    # and on the paper's test cases this case is not one of V2's (it has no candidate)
    ctx["config"] = GEAConfig(n_cases=1, full_cases=0, per_type=1, paper_cases=True)
    rec = _prepare(0, "mug_021-0", ctx)
    assert rec["picks"]["V2"]["any_success"] is False


def test_paper_cases_count_a_case_when_one_of_its_candidates_succeeds(tiny_run, tmp_path):
    """The paper's test sets hold only scenes with a successful grasp: with paper_cases the
    candidates are simulated in GM order until one succeeds, which agrees with simulating all."""
    full = json.loads((tiny_run / "cases.jsonl").read_text().splitlines()[0])
    y = [o == "success" for o in full["outcomes"]]
    config = GEAConfig(n_cases=1, full_cases=0, per_type=1, paper_cases=True)
    r = gea_evaluation([gm_variant()], tmp_path / "run", config, progress=False)
    (case,) = r.records
    assert case["case_id"] == full["case_id"]
    assert case["picks"]["V1"]["any_success"] == any(y)
    # the search stops at the first success in GM order (all ten when none succeeds)
    assert case["trials"] == (y.index(True) + 1 if any(y) else len(y))
    pc = r.summary["paper_cases"]
    assert pc["variants"][0]["n"] == int(any(y))
    assert "scenes with a successful candidate" in (tmp_path / "run" / "report.md").read_text()
    # a run without the setting has no such section, and its config does not name it
    assert (
        gea_evaluation(
            [gm_variant()],
            tmp_path / "plain",
            GEAConfig(n_cases=1, full_cases=0, per_type=1),
            progress=False,
        ).summary["paper_cases"]
        is None
    )
    assert "paper_cases" not in json.loads((tmp_path / "plain" / "config.json").read_text())


def test_paper_case_rates_use_each_variants_own_cases_and_pairs_the_shared_ones():
    from ddg.eval._gea_stats import paper_cases

    def case(v1, k1, v2, k2):
        return {"picks": {"V1": {"outcome": v1, "any_success": k1},
                          "V2": {"outcome": v2, "any_success": k2}}}  # fmt: skip

    s, f = "success", "failure"
    cases = [case(s, True, s, True), case(f, True, s, True), case(f, False, f, True),
             case(f, True, f, False), case(f, False, f, False)]  # fmt: skip
    pc = paper_cases(cases, ["V1", "V2"], ["GM1", "GM2"])
    rows = {r["name"]: r for r in pc["variants"]}
    assert (rows["V1"]["successes"], rows["V1"]["n"]) == (1, 3)
    assert (rows["V2"]["successes"], rows["V2"]["n"]) == (2, 3)
    (p,) = pc["pairs"]
    assert (p["n"], p["a_only"], p["b_only"]) == (2, 0, 1)  # the two cases both count on
    assert p["fisher_p_own_cases"] == pytest.approx(1.0)  # 1/3 against 2/3
    assert paper_cases([{"picks": {"V1": {"outcome": s}}}], ["V1"], ["GM1"]) is None
