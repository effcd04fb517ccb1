"""Convex parts and their cache, the on-disk library (build, resume), user meshes."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import trimesh

from ddg.errors import ConfigError, DatasetError, MeshError
from ddg.objects import ObjectLibrary, convex_parts, generate, load_user_mesh


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("ddg_cache")


@pytest.mark.parametrize("cls", ["knife", "cup"])
def test_convex_parts_are_convex_and_cover_the_mesh(cls, cache):
    mesh = generate(cls, 0).mesh
    parts = convex_parts(mesh, cache_dir=cache)
    assert 1 <= len(parts) <= 60
    assert all(p.is_convex and p.is_watertight and p.volume > 0 for p in parts)
    ratio = sum(p.volume for p in parts) / mesh.volume
    assert 0.9 <= ratio <= 2.0
    # the parts cover the mesh: surface samples lie inside or on some part
    pts = mesh.vertices[:: max(1, len(mesh.vertices) // 300)]
    inside = np.max([trimesh.proximity.signed_distance(p, pts) for p in parts], axis=0)
    assert np.mean(inside > -2e-3) > 0.97


def test_convex_cache_is_hit_and_a_corrupt_entry_rebuilt(tmp_path):
    mesh = generate("knife", 1).mesh
    t0 = time.perf_counter()
    first = convex_parts(mesh, cache_dir=tmp_path)
    t_build = time.perf_counter() - t0
    files = list((tmp_path / "convex").glob("*.npz"))
    assert len(files) == 1
    t0 = time.perf_counter()
    second = convex_parts(mesh, cache_dir=tmp_path)
    t_hit = time.perf_counter() - t0
    assert t_hit < max(0.05, t_build)
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    files[0].write_bytes(b"not an npz")
    third = convex_parts(mesh, cache_dir=tmp_path)
    assert len(third) == len(first)
    assert np.load(files[0]).files  # rewritten and readable again
    assert not list((tmp_path / "convex").glob("*.tmp"))


def test_convex_parts_rejects_unknown_parameters(tmp_path):
    with pytest.raises(ConfigError, match="known: .*threshold"):
        convex_parts(generate("box", 0).mesh, cache_dir=tmp_path, treshold=0.1)


def test_cache_dir_defaults_to_ddg_cache(monkeypatch, tmp_path):
    from ddg.objects import cache_root

    monkeypatch.setenv("DDG_CACHE", str(tmp_path))
    assert cache_root() == tmp_path


def test_library_builds_and_resumes(tmp_path, cache):
    lib = ObjectLibrary(tmp_path / "lib", cache_dir=cache)
    ids = ["box_000", "ball_000", "fork_000"]
    assert lib.build(ids, progress=False) == sorted(ids)
    for oid in ids:
        info = json.loads((tmp_path / "lib" / oid / "info.json").read_text())
        assert info["object_id"] == oid and info["n_parts"] >= 1
        assert (tmp_path / "lib" / oid / "parts.npz").is_file()
    assert lib.build(ids, progress=False) == []
    (tmp_path / "lib" / "ball_000" / "info.json").unlink()
    assert lib.build(ids, progress=False) == ["ball_000"]
    obj = lib.get("fork_000")
    assert obj.fixture is not None and len(obj.fixture_parts) == 5
    assert np.allclose(obj.mesh.vertices, generate("fork", obj.seed).mesh.vertices)
    assert len(lib.parts("box_000")) == 1
    assert lib.info("box_000")["class"] == "box"
    with pytest.raises(DatasetError, match="not built"):
        lib.info("mug_000")


def test_library_list_filters_and_rejects_unknown_values(tmp_path):
    lib = ObjectLibrary(tmp_path)
    assert len(lib.list()) == 294
    assert len(lib.list(split="test")) == 44
    assert all(s.cls == "mug" for s in lib.list(cls="mug"))
    with pytest.raises(ConfigError, match="unknown class 'mugg'"):
        lib.list(cls="mugg")
    with pytest.raises(ConfigError, match="unknown split 'tset'; known: test, train, val"):
        lib.list(split="tset")


def test_user_mesh_round_trip_is_canonical(tmp_path):
    box = trimesh.creation.box(extents=[0.05, 0.04, 0.1])
    box.apply_translation([1.0, 2.0, 3.0])
    path = tmp_path / "box.stl"
    box.export(path)
    m = load_user_mesh(path)
    assert m.is_watertight and m.volume > 0
    assert abs(m.bounds[0, 2]) < 1e-9 and np.allclose(m.bounds[:, :2].mean(0), 0.0, atol=1e-9)


def test_user_mesh_glb_scene_is_concatenated(tmp_path):
    a = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    b = trimesh.creation.icosphere(radius=0.02)
    b.apply_translation([0.1, 0.0, 0.0])
    path = tmp_path / "scene.glb"
    trimesh.Scene([a, b]).export(path)
    assert load_user_mesh(path).volume > a.volume


def test_user_mesh_missing_file_names_the_path(tmp_path):
    with pytest.raises(MeshError, match="not found: .*nope.obj"):
        load_user_mesh(tmp_path / "nope.obj")


def test_user_mesh_unsupported_and_unreadable_list_the_supported(tmp_path):
    p = tmp_path / "mesh.fbx"
    p.write_text("x")
    with pytest.raises(MeshError, match=r"supported: \.obj, \.stl, \.ply, \.glb"):
        load_user_mesh(p)
    q = tmp_path / "broken.ply"
    q.write_bytes(b"\x00garbage")
    with pytest.raises(MeshError, match="supported"):
        load_user_mesh(q)


def test_user_mesh_open_tube_is_capped_into_a_solid(tmp_path):
    tube = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # drop both caps: an open sheet
    sheet = trimesh.Trimesh(tube.vertices, tube.faces[keep])
    path = tmp_path / "sheet.obj"
    sheet.export(path)
    notes = []
    solid = load_user_mesh(path, notify=notes.append)
    assert solid.is_watertight and solid.volume == pytest.approx(tube.volume, rel=1e-6)
    assert "capped 2 holes" in notes[0]


def test_user_mesh_in_millimetres_suggests_a_scale(tmp_path):
    mug = generate("mug", 0).mesh.copy()
    mug.apply_scale(2000.0 / mug.extents.max())
    path = tmp_path / "mug.ply"
    mug.export(path)
    msg = (
        r"largest extent 2000\.0 m; expected 0\.01–0\.5 m"
        r" — is the file in millimetres\? try --scale 0\.001"
    )
    with pytest.raises(MeshError, match=msg):
        load_user_mesh(path)
    assert load_user_mesh(path, scale=0.0001).extents.max() == pytest.approx(0.2)
