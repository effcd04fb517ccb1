"""The `ddg` command: help for every subcommand, JSON output, one clear error per bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from ddg.cli import main

DEMO = Path(__file__).resolve().parents[1] / "data" / "demo"

SUBCOMMANDS = [
    ["demo"],
    ["objects"],
    ["objects", "build"],
    ["objects", "list"],
    ["scene"],
    ["simulate"],
    ["propose"],
    ["eval-gm"],
    ["eval-gea"],
    ["eval-em"],
    ["train-em"],
    ["stats"],
    ["query"],
    ["compact"],
    ["import-ddg"],
    ["export-ddg"],
]


@pytest.mark.parametrize("argv", SUBCOMMANDS, ids=" ".join)
def test_every_subcommand_has_help(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main([*argv, "--help"])
    assert e.value.code == 0
    assert "usage: ddg" in capsys.readouterr().out


def run_json(argv, capsys):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_objects_list_filters_by_class_and_split(capsys):
    rows = run_json(["objects", "list", "--class", "mug"], capsys)
    assert rows and all(r["class"] == "mug" for r in rows)
    test_rows = run_json(["objects", "list", "--split", "test"], capsys)
    assert len(test_rows) == 44


def test_unknown_class_is_one_clear_error(capsys):
    assert main(["objects", "list", "--class", "mugg"]) == 2
    err = capsys.readouterr().err
    assert "unknown class 'mugg'" in err and "bottle" in err and err.count("\n") == 1


def test_scene_prints_kept_views_as_json(capsys):
    out = run_json(["scene", "--object", "can_000", "--seed", "3", "--views", "4"], capsys)
    assert out["scene"]["scene_id"] == "can_000-3"
    assert len(out["views"]) + len(out["discarded"]) == 4
    assert all(v["points"] >= 250 for v in out["views"])


def test_scene_from_a_missing_mesh_file_names_it(tmp_path, capsys):
    missing = tmp_path / "nope.obj"
    assert main(["scene", "--mesh", str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err


def test_scene_from_a_mesh_in_millimetres_suggests_a_scale(tmp_path, capsys):
    path = tmp_path / "mug_mm.stl"
    trimesh.creation.cylinder(radius=40.0, height=100.0).export(path)
    assert main(["scene", "--mesh", str(path)]) == 2
    assert "--scale 0.001" in capsys.readouterr().err
    out = run_json(["scene", "--mesh", str(path), "--scale", "0.001", "--views", "3"], capsys)
    assert out["scene"]["cls"] == "user"


def test_scene_needs_exactly_one_source(capsys):
    assert main(["scene"]) == 2
    assert "exactly one" in capsys.readouterr().err


def test_demo_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "demo.png"
    summary = run_json(["demo", "--object", "can_000", "--out", str(out)], capsys)
    assert out.stat().st_size > 10_000
    assert summary["points"] >= 250


@pytest.mark.parametrize(
    ("argv", "flag", "named"),
    [
        (["propose", "--scene", "can_000-3", "--out", "cands.json"], "--out", ".npz"),
        (["demo", "--out", "demo.jpg"], "--out", ".png"),
        (["record", "--data", "data/demo", "--scene", "x", "--out", "rec.mp4"], "--out", ".rrd"),
        (["eval-em", "--data", "data/demo", "--png", "curves.svg"], "--png", ".png"),
        (["train-em", "--data", "data/demo", "--out", "em.pt"], "--out", ".safetensors"),
    ],
    ids=lambda v: v[0] if isinstance(v, list) else None,
)
def test_an_output_name_of_another_format_is_one_error_naming_the_format(
    argv, flag, named, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    if "data/demo" in argv:
        argv = [str(DEMO) if a == "data/demo" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"ddg: error: {flag} ")
    assert f"name the file with {named}" in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.fixture(scope="module")
def can_grasps(tmp_path_factory):
    from ddg.hands import load_hand
    from ddg.objects import make_object
    from ddg.scene import scene_from_id
    from ddg.sim import power_grasp_for_cylinder

    sc = scene_from_id("can_000-3")
    ext = make_object("can_000").mesh.extents * sc.scale
    w = power_grasp_for_cylinder(
        load_hand("dlr2"), np.array([sc.position[0], sc.position[1], 0.0]), ext[0] / 2, ext[2]
    )
    through_table = w.copy()
    through_table[:, 2] -= 0.2
    path = tmp_path_factory.mktemp("grasps") / "grasps.npz"
    np.savez(path, waypoints=np.stack([w, through_table]), grasp_type=np.array([6, 6]))
    return path


def test_simulate_runs_each_grasp_of_a_file(can_grasps, capsys):
    rows = run_json(["simulate", "--scene", "can_000-3", "--grasps", str(can_grasps)], capsys)
    assert [r["outcome"] for r in rows] == ["success", "collided"]
    assert rows[1]["cause"] == "collided_table"


def test_simulate_rejects_a_grasp_file_of_the_wrong_shape(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, waypoints=np.zeros((2, 10, 26)))
    assert main(["simulate", "--scene", "can_000-3", "--grasps", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "27" in err


def test_simulate_rejects_a_malformed_scene_id(can_grasps, capsys):
    assert main(["simulate", "--scene", "can_000", "--grasps", str(can_grasps)]) == 2
    assert "OBJECT-SEED" in capsys.readouterr().err


def test_simulate_a_mesh_of_your_own_at_the_origin(tmp_path, capsys):
    from ddg.hands import load_hand
    from ddg.sim import power_grasp_for_cylinder

    mesh = tmp_path / "can.stl"
    trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48).export(mesh)
    w = power_grasp_for_cylinder(load_hand("dlr2"), np.zeros(3), 0.033, 0.12)
    grasps = tmp_path / "g.npz"
    np.savez(grasps, waypoints=w[None])
    argv = ["simulate", "--mesh", str(mesh), "--mass", "0.3", "--grasps", str(grasps)]
    rows = run_json(argv, capsys)
    assert [r["outcome"] for r in rows] == ["success"]


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    from ddg.data import DatasetWriter
    from ddg.data._synthetic import synthetic_scene

    root = tmp_path_factory.mktemp("store") / "s"
    with DatasetWriter(root, orphan_age_s=0) as w:
        for i in (0, 30, 60):
            w.write_scene(**synthetic_scene(i))
    return root


def test_stats_prints_the_paper_table(small_store, capsys):
    rows = run_json(["stats", str(small_store)], capsys)
    assert sum(r["scenes"] for r in rows) == 3
    assert main(["stats", str(small_store)]) == 0
    assert "Top % succs" in capsys.readouterr().out


def test_query_filters_and_pages(small_store, capsys):
    everything = run_json(["query", str(small_store), "--limit", "1000"], capsys)
    one_class = everything[0]["class"]
    rows = run_json(["query", str(small_store), "--where", f"class = '{one_class}'"], capsys)
    assert rows and all(r["class"] == one_class for r in rows)
    page = run_json(["query", str(small_store), "--limit", "2", "--offset", "1"], capsys)
    assert [r["grasp_id"] for r in page] == [r["grasp_id"] for r in everything[1:3]]


def test_query_with_a_bad_filter_lists_the_valid_columns(small_store, capsys):
    assert main(["query", str(small_store), "--where", "colour = 1; DROP TABLE x"]) == 2
    err = capsys.readouterr().err
    assert "valid columns" in err and "outcome" in err


def test_export_then_import_keeps_the_grasps(small_store, tmp_path, capsys):
    out = tmp_path / "ddg"
    exported = run_json(["export-ddg", str(small_store), str(out)], capsys)
    imported = run_json(["import-ddg", str(out), str(tmp_path / "back")], capsys)
    assert imported["grasps"] == exported["grasps"] > 0
    assert imported["scenes"] == 3


def test_compact_bounded_merges_and_prunes_keeping_every_grasp(small_store, tmp_path, capsys):
    import shutil

    from ddg.data import Dataset

    root = tmp_path / "s"
    shutil.copytree(small_store, root)
    with Dataset.open(root) as ds:
        before = {g: ds.grasp_arrays(g)["traj_world"] for g in ds.grasps().column("grasp_id")}
    argv = ["compact", str(root), "--array-scenes", "2", "--bounded", "--prune-after", "0"]
    out = run_json([*argv, "--json"], capsys)
    assert (out["arrays_before"], out["arrays_after"], out["pruned"]) == (3, 1, 3)
    assert len(list((root / "arrays").glob("*.zarr"))) == 1
    with Dataset.open(root) as ds:
        for g, traj in before.items():
            np.testing.assert_array_equal(ds.grasp_arrays(g.as_py())["traj_world"], traj)
    assert main(argv) == 0
    assert "array groups 1 → 1" in capsys.readouterr().out


def test_compact_of_a_missing_store_names_it(tmp_path, capsys):
    assert main(["compact", str(tmp_path / "nothing")]) == 2
    assert "nothing" in capsys.readouterr().err


def test_stats_of_a_missing_store_names_it(tmp_path, capsys):
    assert main(["stats", str(tmp_path / "nothing")]) == 2
    assert "nothing" in capsys.readouterr().err


def test_simulate_takes_another_hand(tmp_path, capsys):
    from ddg.hands import load_hand

    shadow = load_hand("shadow")
    w = np.concatenate([[0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0], shadow.open_config])
    grasps = tmp_path / "shadow.npz"
    np.savez(grasps, waypoints=np.stack([w, w])[None])
    argv = ["simulate", "--scene", "can_000-3", "--hand", "shadow", "--grasps", str(grasps)]
    rows = run_json(argv, capsys)
    assert rows[0]["outcome"] == "failure" and rows[0]["cause"] == "no_contact"
    # A grasp file for the built-in hand is refused for the Shadow hand (29 numbers).
    dlr = tmp_path / "dlr.npz"
    np.savez(dlr, waypoints=np.zeros((1, 2, 27)))
    assert main(["simulate", "--scene", "can_000-3", "--hand", "shadow", "--grasps", str(dlr)]) == 2
    assert "29" in capsys.readouterr().err
