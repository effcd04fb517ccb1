"""The scene a grasp command works on: a library scene id, or a user's mesh at the world origin.

A user's mesh (``--mesh``) stands upright with its base at z = 0 at the world origin, unrotated,
in both ``ddg propose`` and ``ddg simulate``, so the grasps one writes the other can run.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ddg.errors import ConfigError

if TYPE_CHECKING:
    from ddg.objects import ObjectModel
    from ddg.scene import Scene


def resolve_scene(
    scene_id: str | None, mesh: Path | None, scale: float, mass: float, friction: float
) -> tuple[Scene, ObjectModel]:
    """(scene, object) for exactly one of ``scene_id`` or ``mesh``."""
    from ddg.objects import ObjectModel, load_user_mesh, make_object
    from ddg.scene import Scene, parse_scene_id, scene_from_id

    if (scene_id is None) == (mesh is None):
        raise ConfigError("give exactly one of --scene ID or --mesh PATH")
    if scene_id is not None:
        object_id, _ = parse_scene_id(scene_id)
        return scene_from_id(scene_id), make_object(object_id)
    if not mass > 0:
        raise ConfigError(f"--mass must be > 0 kg; got {mass}")
    if not friction > 0:
        raise ConfigError(f"--friction must be > 0; got {friction}")
    obj = ObjectModel(
        object_id=f"user_{Path(mesh).stem}",
        cls="user",
        split="user",
        mesh=load_user_mesh(mesh, scale),
    )
    scene = Scene(
        scene_id=f"{obj.object_id}-0",
        object_id=obj.object_id,
        cls="user",
        split="user",
        position=(0.0, 0.0, 0.0),
        quat_wxyz=(1.0, 0.0, 0.0, 0.0),
        scale=1.0,
        mass=float(mass),
        friction=float(friction),
        seed=0,
    )
    return scene, obj
