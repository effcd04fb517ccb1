"""Mesh repair: real-world defects become closed solids that keep their surface, and go through
propose → simulate; only meshes that cannot be made solid are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from ddg.cli import main
from ddg.errors import MeshError
from ddg.objects import WRAP_OFFSET_M, load_user_mesh, repair_mesh, surface_deviation
from ddg.objects._defects import DEFECTS, defective_mesh
from ddg.sim import OUTCOMES

EXPECTED_STAGE = {
    "open_bottom_bottle": "caps",
    "open_bottom_mug": "caps",
    "seams_can": "clean-up",
    "inverted_can": "clean-up",
    "shells_mug": "caps",
    "scan_bottle": "caps",
    "stacked_can": "wrap",
}


def _solid(m: trimesh.Trimesh) -> bool:
    return m.is_watertight and m.is_winding_consistent and m.volume > 0 and m.body_count == 1


@pytest.mark.parametrize("name", DEFECTS)
def test_each_defect_becomes_one_closed_solid_near_its_surface(name):
    broken = defective_mesh(name)
    fixed, report = repair_mesh(broken, name)
    assert _solid(fixed)
    assert report.stage == EXPECTED_STAGE[name]
    # caps and unions keep the original surface; the wrap keeps it within about 1 mm
    limit = 1.2e-3 if report.stage == "wrap" else 1e-4
    assert report.max_deviation_m <= limit
    assert report.mean_deviation_m <= (3e-4 if report.stage == "wrap" else 1e-5)


def test_a_closed_mesh_is_returned_unchanged():
    can = defective_mesh("seams_can")
    can.merge_vertices()
    fixed, report = repair_mesh(can)
    assert report.stage == "none" and not report.changed
    assert np.array_equal(fixed.faces, can.faces)


def test_capping_keeps_the_volume_of_the_closed_original():
    from ddg.objects import generate

    bottle = generate("bottle", 0).mesh
    fixed, _ = repair_mesh(defective_mesh("open_bottom_bottle"))
    assert fixed.volume == pytest.approx(bottle.volume, rel=1e-3)


def test_overlapping_shells_are_united_not_summed():
    shells = defective_mesh("shells_mug")
    fixed, report = repair_mesh(shells)
    assert "united 2 shells" in report.steps
    assert fixed.volume < sum(s.volume for s in shells.split())  # the overlap counted once


def test_wrap_sits_just_outside_the_surface():
    fixed, report = repair_mesh(defective_mesh("stacked_can"))
    can = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=40)
    can.apply_translation([0.0, 0.0, 0.06])
    assert fixed.volume == pytest.approx(can.volume, rel=0.03)
    # the deviation measure itself: the reference against a copy shrunk by 2 mm is 2 mm off
    shrunk = trimesh.creation.cylinder(radius=0.031, height=0.116, sections=40)
    shrunk.apply_translation([0.0, 0.0, 0.06])
    dmax, dmean = surface_deviation(can, shrunk)
    assert dmean == pytest.approx(2e-3, rel=0.1) and report.max_deviation_m < dmax
    assert 0.5 * WRAP_OFFSET_M < report.mean_deviation_m < 5e-4


def test_a_flat_sheet_and_an_empty_mesh_are_refused():
    square = [[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]]
    sheet = trimesh.Trimesh(square, [[0, 1, 2], [0, 2, 3]])
    with pytest.raises(MeshError, match="sheet.obj is flat"):
        repair_mesh(sheet, "sheet.obj")
    with pytest.raises(MeshError, match="no triangles"):
        repair_mesh(trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), "empty.obj")


def test_loading_an_open_mesh_repairs_it_and_says_so(tmp_path):
    path = tmp_path / "bottle.obj"
    defective_mesh("open_bottom_bottle").export(path)
    notes: list[str] = []
    mesh = load_user_mesh(path, notify=notes.append)
    assert _solid(mesh)
    assert len(notes) == 1 and notes[0].startswith("mesh bottle.obj was not a closed solid: ")
    assert "capped 1 hole" in notes[0] and "within 0.00 mm" in notes[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", DEFECTS)
def test_each_defect_goes_through_propose_and_simulate(name, tmp_path, capsys):
    path = tmp_path / f"{name}.obj"
    defective_mesh(name).export(path)
    grasps = tmp_path / "grasps.npz"
    argv = ["--mesh", str(path), "--json"]
    assert main(["propose", *argv, "--top", "2", "--out", str(grasps)]) == 0
    captured = capsys.readouterr()
    assert len(json.loads(captured.out)["proposals"]) == 2
    # trimesh's OBJ reader already welds a triangle soup, so the seams need no repair from a file
    noted = f"ddg: note: mesh {name}.obj was not a closed solid" in captured.err
    assert noted == (name != "seams_can")
    assert main(["simulate", *argv, "--grasps", str(grasps)]) == 0
    trials = json.loads(capsys.readouterr().out)
    assert len(trials) == 2
    assert all(t["outcome"] in OUTCOMES for t in trials)
