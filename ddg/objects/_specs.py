"""The deterministic 294-object library: ids, splits and seeds.

Paper, section "Features and Constraints of the Virtual Environment": 294 objects, 1 (dustpan) to
25 (bottles) per class; 250 objects of all 20 classes for training and validation and 44 objects
of 19 classes for testing. Here the last ``test_count`` indices of each class are its test
objects (dustpan, with one object, has none); about 10 % of the other 250 (at least one per
class with >= 3 objects, 25 in all) are validation, picked by the smallest id hashes. Seeds are
derived from the id alone (sha256), so one class's count never changes another's objects.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

from ddg.errors import ConfigError, known
from ddg.objects._classes import CLASS_INFO, CLASSES, check_class
from ddg.objects._model import ObjectModel, generate

SPLITS: tuple[str, ...] = ("train", "val", "test")
"""The library's splits."""

VAL_FRACTION = 0.1
"""Share of each class's non-test objects that go to validation."""


@dataclass(frozen=True)
class ObjectSpec:
    """The identity of one library object.

    Attributes:
        object_id: ``f"{cls}_{index:03d}"``, e.g. ``"mug_007"``.
        cls: class name.
        split: ``"train"``, ``"val"`` or ``"test"``.
        seed: generator seed, derived from ``object_id`` (see :func:`seed_for`).
        index: index of the object within its class, from 0.
    """

    object_id: str
    cls: str
    split: str
    seed: int
    index: int


def seed_for(object_id: str) -> int:
    """A 63-bit seed from the sha256 of ``object_id`` (stable across runs and machines)."""
    d = hashlib.sha256(f"ddg.objects/{object_id}".encode()).digest()
    return int.from_bytes(d[:8], "little") >> 1


@lru_cache(maxsize=1)
def _specs() -> tuple[ObjectSpec, ...]:
    out = []
    for cls in CLASSES:
        info = CLASS_INFO[cls]
        ids = [f"{cls}_{i:03d}" for i in range(info.count)]
        n_fit = info.count - info.test_count
        n_val = max(1, round(VAL_FRACTION * n_fit)) if info.count >= 3 else 0
        val = set(sorted(ids[:n_fit], key=seed_for)[:n_val])
        for i, oid in enumerate(ids):
            split = "test" if i >= n_fit else ("val" if oid in val else "train")
            out.append(ObjectSpec(oid, cls, split, seed_for(oid), i))
    return tuple(out)


def library_specs() -> list[ObjectSpec]:
    """All 294 library objects, in class order then index order."""
    return list(_specs())


def spec(object_id: str) -> ObjectSpec:
    """The spec of one library id; an unknown id raises ConfigError saying what is valid."""
    for s in _specs():
        if s.object_id == object_id:
            return s
    cls = object_id.rsplit("_", 1)[0]
    if cls not in CLASS_INFO:
        raise ConfigError(
            f"unknown object id {object_id!r}: unknown class {cls!r}; known: {known(CLASSES)}"
        )
    n = CLASS_INFO[cls].count
    raise ConfigError(
        f"unknown object id {object_id!r}; class {cls!r} has ids {cls}_000 .. {cls}_{n - 1:03d}"
    )


def select(cls: str | None = None, split: str | None = None) -> list[ObjectSpec]:
    """Library specs filtered by class and/or split; unknown values raise ConfigError."""
    if cls is not None:
        check_class(cls)
    if split is not None and split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}; known: {known(SPLITS)}")
    return [
        s for s in _specs() if (cls is None or s.cls == cls) and (split is None or s.split == split)
    ]


def make_object(spec_or_id: ObjectSpec | str) -> ObjectModel:
    """Generate the library object named by an :class:`ObjectSpec` or an id like ``"mug_007"``."""
    s = spec(spec_or_id) if isinstance(spec_or_id, str) else spec_or_id
    if not isinstance(s, ObjectSpec):
        raise ConfigError(f"expected an ObjectSpec or an object id string, got {type(s).__name__}")
    return generate(s.cls, s.seed, object_id=s.object_id, split=s.split)
