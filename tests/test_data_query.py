"""Index queries: pushed-down filters, --where validation, the statistics table."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.data import Dataset, DatasetWriter, GraspRecord, format_stats, query_grasps, store_stats
from ddg.data import _arrays as arrays_mod
from ddg.data._synthetic import synthetic_scene
from ddg.errors import ConfigError


@pytest.fixture(scope="session")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("query") / "s"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in (0, 30, 60, 90):  # bottles, bowls, boxes, cans: several classes
        w.write_scene(**synthetic_scene(i))
    w.close()
    return root


def test_class_filter_returns_only_that_class_and_reads_no_arrays(store, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("arrays touched by an index query")

    monkeypatch.setattr(arrays_mod.ShardArrays, "rows", boom)
    ds = Dataset.open(store)
    classes = set(ds.grasps(columns=["class"]).column(0).to_pylist())
    assert len(classes) > 1
    one = sorted(classes)[0]
    t = ds.grasps(f"class = '{one}'", columns=["class", "grasp_id"])
    assert set(t.column("class").to_pylist()) == {one} and t.num_rows == ds.count(
        f"class = '{one}'"
    )


def test_grasp_arrays_reads_only_the_rows_asked(store, monkeypatch):
    ds = Dataset.open(store)
    gid = ds.grasps(limit=1, offset=7, order_by="grasp_id").column("grasp_id")[0].as_py()
    seen = []
    real = arrays_mod.ShardArrays.rows

    def rows(self, name, start, stop):
        seen.append((name, stop - start))
        return real(self, name, start, stop)

    monkeypatch.setattr(arrays_mod.ShardArrays, "rows", rows)
    ds.grasp_arrays(gid)
    assert ("traj_world", 1) in seen and ("depth", 1) in seen
    assert all(n <= 30 for _, n in seen)  # one recording's frames at most


def test_limit_offset_order(store):
    ds = Dataset.open(store)
    all_ids = ds.grasps(columns=["grasp_id"], order_by="grasp_id").column(0).to_pylist()
    page = ds.grasps(columns=["grasp_id"], limit=5, offset=3, order_by="grasp_id desc")
    assert page.column(0).to_pylist() == all_ids[::-1][3:8]


@pytest.mark.parametrize(
    "where",
    [
        "clas = 'mug'",
        "outcome = 'failure'; DROP TABLE x",
        "outcome = 'failure' -- comment",
        "grasp_id IN (SELECT 1)",
        "read_csv('/etc/passwd') IS NULL",
        "outcome = 'x' UNION SELECT * FROM read_parquet('a')",
        "COPY x TO 'y'",
        "(outcome = 'failure'",
        "outcome = 'a' /* c */",
    ],
)
def test_where_rejects_unknown_columns_and_injection(store, where):
    with pytest.raises(ConfigError, match="valid columns: grasp_id, scene_id") as err:
        Dataset.open(store).grasps(where)
    assert str(err.value).count("valid columns") == 1


def test_where_accepts_ordinary_filters(store):
    ds = Dataset.open(store)
    n = ds.count("class = 'bottle' AND outcome = 'failure'")
    assert n == ds.count("\"class\" = 'bottle' and not (outcome <> 'failure')")
    assert ds.count("likelihood BETWEEN -3 AND 0 OR gm_rank IN (0, 1)") > 0
    assert ds.count("cause IS NULL") == ds.count("outcome = 'success'")
    assert ds.count("lower(grasp_type_name) LIKE 'pinch%'") >= 0
    with pytest.raises(ConfigError, match="unknown column 'nope'"):
        ds.grasps(columns=["nope"])


def test_query_grasps_returns_json_ready_rows(store):
    rows = query_grasps(store, "outcome = 'collided'", limit=3)
    assert all(r["outcome"] == "collided" for r in rows) and len(rows) <= 3
    assert set(rows[0]) >= {"grasp_id", "class", "cause"} if rows else True


def _hand_made(root):
    """Two train scenes, one test scene; known outcomes (rank 0 first-listed or not)."""
    w = DatasetWriter(root, orphan_age_s=0)
    base = synthetic_scene(0)
    plans = {  # scene index → outcomes by gm_rank
        0: ["success", "failure", "collided", "success"],
        1: ["collided", "success", "success"],
        250: ["failure", "failure"],
    }
    for i, outcomes in plans.items():
        kw = synthetic_scene(i, n_grasps=len(outcomes), recordings=False)
        order = list(range(len(outcomes)))[::-1]  # write rank 0 last: the rule must find it
        grasps = [
            GraspRecord(
                0, 0, -r, r, outcomes[r], "collided_table" if outcomes[r] == "collided" else None
            )
            for r in order
        ]
        w.write_scene(**{**kw, "grasps": grasps, "recordings": None})
    w.close()
    del base
    return {r["split"]: r for r in store_stats(root)}


def test_stats_match_a_hand_made_store(tmp_path):
    rows = _hand_made(tmp_path / "s")
    splits = {synthetic_scene(i)["scene"].split for i in (0, 1, 250)}
    assert splits == {"train", "test"}
    tr, te = rows["train"], rows["test"]
    assert (tr["scenes"], tr["top_succs"], tr["top_fails"], tr["top_pct"]) == (2, 1, 1, 50.0)
    assert (tr["grasps"], tr["succs"], tr["fails"], tr["collided"]) == (7, 4, 3, 2)
    assert tr["pct"] == pytest.approx(57.1)
    assert (te["scenes"], te["top_succs"], te["top_fails"], te["grasps"], te["fails"]) == (
        1,
        0,
        1,
        2,
        2,
    )
    assert tr["name"] == "DS1-Tr" and te["name"] == "DS1-Te"
    text = format_stats(list(rows.values()))
    assert "DS1-Tr" in text and "57.1%" in text


def test_stats_by_class(store):
    rows = Dataset.open(store).stats(group_by=["class"])
    assert sum(r["grasps"] for r in rows) == 48 and np.all([r["scenes"] == 1 for r in rows])


def test_a_store_written_before_the_emg_column_reads_it_as_null_and_can_be_scored(tmp_path):
    import pyarrow.parquet as pq

    from ddg.data._layout import Layout
    from ddg.data._scores import write_scores

    root = tmp_path / "old"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in (0, 30):
        w.write_scene(**synthetic_scene(i))
    w.close()
    layout = Layout(root)
    for s in layout.committed_shards():  # as a store written before the column existed
        path = layout.grasps_file(s)
        t = pq.read_table(path)
        pq.write_table(t.drop_columns(["emg"]), path)
    ds = Dataset.open(root)
    n = ds.count()
    t = ds.grasps(columns=["grasp_id", "emg", "em1"])
    assert t.num_rows == n and t.column("emg").null_count == n
    assert ds.count("emg IS NULL") == n and ds.count("emg > 0.5") == 0
    ids = t.column("grasp_id").to_numpy()
    scores = np.linspace(0.0, 1.0, n, dtype=np.float32)
    assert write_scores(root, "emg", ids, scores) == n
    back = Dataset.open(root).grasps(columns=["grasp_id", "emg"])
    cols = (back.column("grasp_id").to_pylist(), back.column("emg").to_pylist())
    got = dict(zip(*cols, strict=True))
    np.testing.assert_allclose([got[int(i)] for i in ids], scores)
    with pytest.raises(ConfigError, match="not one of em1, em2, em3, emg"):
        write_scores(root, "em9", ids, scores)


def test_an_open_dataset_sees_scores_rewritten_in_place(tmp_path):
    """The query connection caches Parquet footers; a shard rewritten under the same name (as
    write_scores does, within the same second) must be read afresh, not through its old
    footer."""
    from ddg.data._scores import write_scores

    root = tmp_path / "s"
    w = DatasetWriter(root, orphan_age_s=0)
    for i in (0, 30):
        w.write_scene(**synthetic_scene(i))
    w.close()
    ds = Dataset.open(root)
    n = ds.count()
    assert ds.count("em1 IS NULL") == n  # footers read (and cached) before the rewrite
    ids = ds.grasps(columns=["grasp_id"]).column(0).to_numpy()
    for value in (0.25, 0.75):
        write_scores(root, "em1", ids, np.full(n, value, np.float32))
        got = ds.grasps(columns=["em1"]).column(0).to_numpy()
        np.testing.assert_allclose(got, value)
        assert ds.count("em1 > 0.5") == (n if value > 0.5 else 0)
