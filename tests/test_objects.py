"""Procedural classes, the mass table, the 294-object library specs."""

from __future__ import annotations

import numpy as np
import pytest

from ddg.errors import ConfigError, DdgError
from ddg.objects import (
    CLASS_INFO,
    CLASSES,
    FULL_ROTATION_CLASSES,
    MASS_RANGES_KG,
    MAX_FACES,
    STAND_CLASSES,
    generate,
    library_specs,
    make_object,
)

SEEDS = (0, 1, 7)

PAPER_MASS_G = {
    "bottle": (30, 70),
    "bowl": (50, 400),
    "box": (50, 500),
    "can": (200, 400),
    "cup": (30, 330),
    "fork": (40, 80),
    "pan": (150, 450),
    "plate": (40, 80),
    "scissors": (50, 150),
    "shaker": (100, 160),
    "spatula": (40, 80),
    "spoon": (40, 80),
    "teacup": (150, 250),
    "teapot": (500, 800),
    "jug": (80, 200),
    "knife": (50, 150),
    "mug": (250, 350),
    "funnel": (40, 80),
    "ball": (50, 70),
    "dustpan": (100, 150),
}


def test_classes_are_the_papers_twenty_in_table_order():
    assert CLASSES == tuple(PAPER_MASS_G)
    assert FULL_ROTATION_CLASSES == ("mug", "cup")


def test_mass_table_matches_the_paper_in_kg():
    assert set(MASS_RANGES_KG) == set(CLASSES)
    for c, (lo, hi) in PAPER_MASS_G.items():
        assert MASS_RANGES_KG[c] == pytest.approx((lo / 1000, hi / 1000))


@pytest.mark.parametrize("cls", CLASSES)
def test_every_class_builds_watertight_canonical_meshes_in_its_size_range(cls):
    lo, hi = CLASS_INFO[cls].size_range_m
    for seed in SEEDS:
        obj = generate(cls, seed)
        m = obj.mesh
        assert m.is_watertight and m.is_winding_consistent
        assert m.volume > 0
        assert len(m.faces) <= MAX_FACES
        assert lo <= obj.max_extent <= hi, (cls, seed, obj.max_extent)
        assert obj.object_id == f"{cls}_s{seed}"
        if cls in STAND_CLASSES:
            f = obj.fixture
            assert f is not None and f.is_watertight and f.volume > 0
            assert abs(f.bounds[0, 2]) < 1e-12
            assert len(obj.fixture_parts) == 5
            assert all(p.is_convex and p.is_watertight for p in obj.fixture_parts)
            assert sum(p.volume for p in obj.fixture_parts) == pytest.approx(f.volume, rel=1e-6)
            # the utensil rests on the socket floor, inside the socket, and reaches above it
            floor = obj.fixture_parts[0].bounds[1, 2]
            assert m.bounds[0, 2] == pytest.approx(floor, abs=1e-9)
            assert m.bounds[1, 2] > f.bounds[1, 2] + 0.05
            assert not any(p.contains(m.vertices).any() for p in obj.fixture_parts)
        else:
            assert obj.fixture is None and obj.fixture_parts == ()
            assert abs(m.bounds[0, 2]) < 1e-12
            fp = m.vertices[m.vertices[:, 2] < 1e-3, :2]
            assert np.linalg.norm(0.5 * (fp.min(0) + fp.max(0))) < 5e-3


@pytest.mark.parametrize("cls", CLASSES)
def test_same_seed_same_bytes_different_seed_different_shape(cls):
    a, b = generate(cls, 3), generate(cls, 3)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert a.content_hash == b.content_hash
    c = generate(cls, 4)
    assert not np.allclose(np.sort(a.extents), np.sort(c.extents), atol=1e-3)


def test_generate_accepts_a_generator():
    obj = generate("mug", np.random.default_rng(5))
    assert obj.mesh.is_watertight


def test_unknown_class_lists_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown class 'mugg'; known: ball, bottle"):
        generate("mugg", 0)


def test_vessels_are_hollow_and_handles_are_loops():
    for cls in ("mug", "cup", "bowl", "teacup", "jug", "pan"):
        m = generate(cls, 0).mesh
        assert m.volume < 0.5 * m.convex_hull.volume, cls
    for cls in ("mug", "teacup", "jug", "teapot"):
        # a loop handle makes the surface genus >= 1 (Euler characteristic <= 0)
        assert generate(cls, 0).mesh.euler_number <= 0, cls
    # two finger loops
    assert generate("scissors", 0).mesh.euler_number <= -2


def test_library_has_294_objects_with_the_papers_splits():
    specs = library_specs()
    assert len(specs) == 294
    assert len({s.object_id for s in specs}) == 294
    fit = [s for s in specs if s.split != "test"]
    test = [s for s in specs if s.split == "test"]
    assert len(fit) == 250 and len({s.cls for s in fit}) == 20
    assert len(test) == 44 and len({s.cls for s in test}) == 19
    assert "dustpan" not in {s.cls for s in test}
    counts = {c: sum(s.cls == c for s in specs) for c in CLASSES}
    assert counts["dustpan"] == 1 and counts["bottle"] == 25
    assert min(counts.values()) == 1 and max(counts.values()) == 25
    val = [s for s in specs if s.split == "val"]
    assert 20 <= len(val) <= 30
    for c in CLASSES:
        if counts[c] >= 3:
            assert any(s.cls == c for s in val), c
    assert specs[0].object_id == "bottle_000"


def test_library_is_deterministic_and_seeds_come_from_ids():
    a, b = library_specs(), library_specs()
    assert a == b
    assert len({s.seed for s in a}) == 294
    obj = make_object("mug_007")
    assert obj.object_id == "mug_007" and obj.cls == "mug"
    assert np.array_equal(
        obj.mesh.vertices, make_object(a[[s.object_id for s in a].index("mug_007")]).mesh.vertices
    )


def test_unknown_object_id_says_what_is_valid():
    with pytest.raises(ConfigError, match="mug_000 .. mug_023"):
        make_object("mug_999")
    with pytest.raises(DdgError, match="known: ball"):
        make_object("mugg_000")
