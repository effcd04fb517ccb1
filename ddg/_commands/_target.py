"""The scene a grasp command works on: a library scene id, or a user's mesh at the world origin.

A user's mesh (``--mesh``) stands upright with its base at z = 0 at the world origin, unrotated,
in both ``ddg propose`` and ``ddg simulate``, so the grasps one writes the other can run.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from ddg.errors import ConfigError

if TYPE_CHECKING:
    from ddg.objects import ObjectModel
    from ddg.scene import Scene


def user_object(mesh: Path, scale: float) -> ObjectModel:
    """A user's mesh file as an object of class ``user`` (unit-checked by ``load_user_mesh``)."""
    from ddg.objects import ObjectModel, load_user_mesh

    return ObjectModel(
        object_id=f"user_{Path(mesh).stem}",
        cls="user",
        split="user",
        mesh=load_user_mesh(mesh, scale=scale),
    )


@dataclasses.dataclass
class SceneTarget:
    """Pick exactly one of ``--scene`` or ``--mesh``."""

    scene: str | None = None
    """Library scene id OBJECT-SEED, e.g. mug_007-42 (the scene `ddg scene` samples)."""
    mesh: Path | None = None
    """A mesh file of your own instead: upright, base at z = 0, at the world origin."""
    scale: float = 1.0
    """Scale applied to --mesh (e.g. 0.001 for a file in millimetres)."""
    mass: float = 0.15
    """Mass of a --mesh object, kg."""
    friction: float = 1.0
    """Sliding friction of a --mesh object (MuJoCo units; the paper samples U[0.5, 1])."""

    def resolve(self) -> tuple[Scene, ObjectModel]:
        """(scene, object) of the chosen target."""
        from ddg.objects import make_object
        from ddg.scene import Scene, parse_scene_id, scene_from_id

        if (self.scene is None) == (self.mesh is None):
            raise ConfigError("give exactly one of --scene ID or --mesh PATH")
        if self.scene is not None:
            object_id, _ = parse_scene_id(self.scene)
            return scene_from_id(self.scene), make_object(object_id)
        if not self.mass > 0:
            raise ConfigError(f"--mass must be > 0 kg; got {self.mass}")
        if not self.friction > 0:
            raise ConfigError(f"--friction must be > 0; got {self.friction}")
        obj = user_object(self.mesh, self.scale)
        scene = Scene(
            scene_id=f"{obj.object_id}-0",
            object_id=obj.object_id,
            cls="user",
            split="user",
            position=(0.0, 0.0, 0.0),
            quat_wxyz=(1.0, 0.0, 0.0, 0.0),
            scale=1.0,
            mass=float(self.mass),
            friction=float(self.friction),
            seed=0,
        )
        return scene, obj
