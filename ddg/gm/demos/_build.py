"""Building, storing and loading the ten demonstrations (one per grasp type).

Each demonstration is a training-split library object in a scene sampled from a fixed seed,
with the friction fixed at 1.0 and the mass at its class's midpoint (a robust demonstration,
independent of the randomised physics), captured from several views, grasped by its type's
recipe, and checked by one simulated trial. Files: ``ddg/gm/demos/data/<grasp_type>.npz``.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np

from ddg.capture import capture_scene
from ddg.errors import ConfigError, DdgError, known
from ddg.gm._demonstration import GRASP_TYPES, Demonstration
from ddg.gm.demos._contact import ObjectDistance
from ddg.gm.demos._plan import realise
from ddg.gm.demos._recipes import RECIPES, Setup
from ddg.hands import load_hand
from ddg.objects import FULL_ROTATION_CLASSES, MASS_RANGES_KG, make_object
from ddg.scene import sample_scene
from ddg.sim import simulate

__all__ = [
    "DATA_DIR",
    "DEMO_OBJECTS",
    "DEMO_FRICTION",
    "build_demonstration",
    "controlled_scene",
    "demonstration_path",
    "demo_scene",
    "load_demonstrations",
    "stored_outcome",
]

DATA_DIR = Path(__file__).parent / "data"
"""Where the demonstration files live."""

DEMO_FRICTION = 1.0
"""Sliding friction of every demonstration scene (the top of the paper's U[0.5, 1])."""

DEMO_OBJECTS: dict[str, tuple[str, int]] = {
    "pinch_support": ("teacup_002", 0),
    "pinch": ("teacup_001", 0),
    "pinch_bottom": ("bowl_005", 0),
    "rim_side": ("bowl_002", 0),
    "rim": ("cup_000", 0),
    "power_edge": ("pan_001", 0),
    "power": ("can_000", 0),
    "power_tube": ("spatula_000", 0),
    "handle": ("jug_011", 0),
    "tripod": ("shaker_001", 0),
}
"""Grasp type -> (training object id, scene seed)."""

N_VIEWS = 6
"""Views rendered per demonstration (views with too few object points are dropped)."""

VOXEL = 0.0025
"""Each view's cloud keeps one point per cube of this side, m (the views overlap heavily)."""

_OUTCOME = re.compile(r"trial outcome: (\w+)")


def demonstration_path(grasp_type_name: str) -> Path:
    """Path of the stored demonstration of one grasp type."""
    if grasp_type_name not in GRASP_TYPES:
        raise ConfigError(f"unknown grasp type {grasp_type_name!r}; known: {known(GRASP_TYPES)}")
    return DATA_DIR / f"{grasp_type_name}.npz"


def controlled_scene(object_id: str, seed: int):
    """(ObjectModel, Scene): the seeded scene of ``object_id`` with friction
    :data:`DEMO_FRICTION`, the class's midpoint mass (kg), and standing upright (a mug or cup,
    randomly rotated in the paper's scenes, keeps only its random yaw)."""
    obj = make_object(object_id)
    scene = sample_scene(obj, seed)
    lo, hi = MASS_RANGES_KG[obj.cls]
    scene = dataclasses.replace(scene, friction=DEMO_FRICTION, mass=0.5 * (lo + hi))
    if obj.cls in FULL_ROTATION_CLASSES:
        yaw = np.random.default_rng([seed, 7]).uniform(0.0, 2.0 * np.pi)
        quat = (float(np.cos(yaw / 2)), 0.0, 0.0, float(np.sin(yaw / 2)))
        scene = dataclasses.replace(scene, quat_wxyz=quat, position=(*scene.position[:2], 0.0))
    return obj, scene


def demo_scene(grasp_type_name: str):
    """(ObjectModel, Scene) of a grasp type's demonstration (see :func:`controlled_scene`)."""
    if grasp_type_name not in DEMO_OBJECTS:
        raise ConfigError(f"unknown grasp type {grasp_type_name!r}; known: {known(DEMO_OBJECTS)}")
    return controlled_scene(*DEMO_OBJECTS[grasp_type_name])


def _thin(points: np.ndarray) -> np.ndarray:
    """(M, 3) the first point (in sensor order) in each occupied :data:`VOXEL` cube."""
    keys = np.floor(points / VOXEL).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def _cloud(scene, obj) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cap = capture_scene(scene, obj, n_views=N_VIEWS)
    if len(cap.views) < 3:
        raise DdgError(f"{scene.scene_id}: only {len(cap.views)} usable views; need >= 3")
    clouds = [_thin(np.asarray(v.cloud.points, dtype=np.float32)) for v in cap.views]
    viewpoints = np.stack([np.asarray(v.view.position, dtype=np.float64) for v in cap.views])
    index = np.concatenate([np.full(len(c), i, dtype=np.int16) for i, c in enumerate(clouds)])
    return np.concatenate(clouds), viewpoints, index


def build_demonstration(grasp_type_name: str, hand: str = "dlr2") -> tuple[Demonstration, str]:
    """Build one demonstration and run its trial; returns (demonstration, outcome).

    The trial's outcome, cause and lift drift are written into the notes
    (``"trial outcome: success"``), which :func:`stored_outcome` reads back.
    """
    if grasp_type_name not in RECIPES:
        raise ConfigError(f"no recipe for {grasp_type_name!r}; known: {known(RECIPES)}")
    h = load_hand(hand)
    obj, scene = demo_scene(grasp_type_name)
    mesh = scene.place(obj.mesh)
    plan = RECIPES[grasp_type_name](Setup(h, obj, scene, mesh))
    real = realise(h, plan, ObjectDistance(mesh))
    result = simulate(scene, real.waypoints)
    cloud, viewpoints, index = _cloud(scene, obj)
    near = [n for n, d in zip(h.links, real.link_distance, strict=True) if d < 0.01]
    drift = ", ".join("nan" if np.isnan(v) else f"{v:.3f}" for v in result.lift_drift)
    notes = (
        f"{plan.notes}. Scene friction fixed at {DEMO_FRICTION} and mass at the class midpoint "
        f"{scene.mass:.3f} kg. Links within 1 cm: {', '.join(near)}. Closing fractions: "
        + ", ".join(f"{f} {t:.2f}" for f, t in real.travelled.items())
        + f". trial outcome: {result.outcome} (cause {result.cause}; drift {drift})"
    )
    demo = Demonstration(
        name=f"{grasp_type_name}:{obj.object_id}",
        grasp_type=GRASP_TYPES.index(grasp_type_name),
        hand=h.name,
        object_id=obj.object_id,
        scene=scene.to_dict(),
        waypoints=real.waypoints,
        pregrasp_config=real.pregrasp,
        cloud=cloud,
        viewpoints=viewpoints,
        view_index=index,
        notes=notes,
    )
    return demo, result.outcome


def stored_outcome(demo: Demonstration) -> str | None:
    """The trial outcome recorded in a demonstration's notes, or None."""
    m = _OUTCOME.search(demo.notes)
    return None if m is None else m.group(1)


def load_demonstrations(hand: str = "dlr2") -> list[Demonstration]:
    """The stored demonstrations for ``hand``, ordered by grasp type (GRASP_TYPES order).

    A missing file is a DdgError naming it and the script that writes it.
    """
    out = []
    for name in GRASP_TYPES:
        path = demonstration_path(name)
        if not path.is_file():
            raise DdgError(
                f"demonstration file missing: {path}; run scripts/make_demonstrations.py"
            )
        demo = Demonstration.load(path)
        if demo.hand == hand:
            out.append(demo)
    if not out:
        raise DdgError(f"no stored demonstrations for hand {hand!r}; they are for dlr2")
    return out
