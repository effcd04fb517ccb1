"""The paper's 20 object classes and their per-class facts (mass, size, library counts).

Paper, section "Features and Constraints of the Virtual Environment": 294 objects from 20 classes,
1 (dustpan) to 25 (bottles) objects per class, 250 objects of all 20 classes for training and
validation, 44 objects of 19 classes for testing; masses drawn uniformly from the class ranges of
its mass table (grams there, kilograms here); mugs and cups get fully random 3-D rotations, every
other class stands upright with a random yaw; long thin utensils stand in a short, heavy stand.
"""

from __future__ import annotations

from dataclasses import dataclass

from ddg.errors import ConfigError, known

CLASSES: tuple[str, ...] = (
    "bottle",
    "bowl",
    "box",
    "can",
    "cup",
    "fork",
    "pan",
    "plate",
    "scissors",
    "shaker",
    "spatula",
    "spoon",
    "teacup",
    "teapot",
    "jug",
    "knife",
    "mug",
    "funnel",
    "ball",
    "dustpan",
)
"""The paper's 20 classes, in the order of its mass table."""

_MASS_G = {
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

MASS_RANGES_KG: dict[str, tuple[float, float]] = {
    c: (lo / 1000.0, hi / 1000.0) for c, (lo, hi) in _MASS_G.items()
}
"""Per-class (min, max) mass in kg, the paper's mass table (grams) divided by 1000."""

FULL_ROTATION_CLASSES: tuple[str, ...] = ("mug", "cup")
"""Classes placed with a fully random 3-D rotation (paper); all others upright with random yaw."""

STAND_CLASSES: tuple[str, ...] = ("fork", "spatula", "spoon", "knife", "scissors")
"""Classes that stand upright in a static, heavy stand (paper: long/thin kitchen utensils).

Scissors are flat (about 8 mm thick) and lying on the table they could only be grasped by
touching the table, so they stand in the stand too, blades down and finger loops up; this also
matches the paper listing scissors among the classes its grasps succeed on.
"""

# (objects in the library, of which test); sums: 294 objects, 44 test, dustpan absent from test
_COUNTS = {
    "bottle": (25, 4),
    "bowl": (20, 3),
    "box": (22, 3),
    "can": (20, 3),
    "cup": (22, 3),
    "fork": (12, 2),
    "pan": (12, 2),
    "plate": (16, 2),
    "scissors": (10, 2),
    "shaker": (14, 2),
    "spatula": (10, 2),
    "spoon": (16, 2),
    "teacup": (16, 2),
    "teapot": (10, 2),
    "jug": (14, 2),
    "knife": (12, 2),
    "mug": (24, 3),
    "funnel": (10, 2),
    "ball": (8, 1),
    "dustpan": (1, 0),
}

# largest extent (m) of the graspable mesh, from the generators' parameter ranges
_SIZE_M = {
    "bottle": (0.15, 0.30),
    "bowl": (0.10, 0.20),
    "box": (0.06, 0.22),
    "can": (0.07, 0.17),
    "cup": (0.07, 0.16),
    "fork": (0.15, 0.22),
    "pan": (0.24, 0.42),
    "plate": (0.14, 0.25),
    "scissors": (0.12, 0.22),
    "shaker": (0.07, 0.14),
    "spatula": (0.23, 0.34),
    "spoon": (0.14, 0.22),
    "teacup": (0.08, 0.16),
    "teapot": (0.15, 0.30),
    "jug": (0.14, 0.27),
    "knife": (0.17, 0.27),
    "mug": (0.09, 0.16),
    "funnel": (0.08, 0.17),
    "ball": (0.060, 0.076),
    "dustpan": (0.24, 0.42),
}


@dataclass(frozen=True)
class ClassInfo:
    """Per-class facts.

    Attributes:
        name: class name, one of :data:`CLASSES`.
        mass_range_kg: (min, max) mass in kg from the paper's mass table.
        size_range_m: (min, max) largest extent in metres of the graspable mesh.
        count: objects of this class in the 294-object library.
        test_count: of those, objects in the test split.
        in_stand: the object stands in a static stand fixture.
        full_rotation: placed with a fully random 3-D rotation instead of a random yaw.
    """

    name: str
    mass_range_kg: tuple[float, float]
    size_range_m: tuple[float, float]
    count: int
    test_count: int
    in_stand: bool
    full_rotation: bool


CLASS_INFO: dict[str, ClassInfo] = {
    c: ClassInfo(
        name=c,
        mass_range_kg=MASS_RANGES_KG[c],
        size_range_m=_SIZE_M[c],
        count=_COUNTS[c][0],
        test_count=_COUNTS[c][1],
        in_stand=c in STAND_CLASSES,
        full_rotation=c in FULL_ROTATION_CLASSES,
    )
    for c in CLASSES
}
"""Per-class facts, keyed by class name."""


def check_class(cls: str) -> str:
    """Return ``cls`` if it is one of :data:`CLASSES`, else raise ConfigError listing them."""
    if cls not in CLASS_INFO:
        raise ConfigError(f"unknown class {cls!r}; known: {known(CLASSES)}")
    return cls
