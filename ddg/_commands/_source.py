"""Where a command's object comes from: a library id, a class + seed, or a user's mesh file."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from ddg.errors import ConfigError

if TYPE_CHECKING:
    from ddg.objects import ObjectModel
    from ddg.scene import SceneConfig


@dataclasses.dataclass
class ObjectSource:
    """Pick exactly one of ``--object`` or ``--mesh``."""

    object: str | None = None
    """Library object id, e.g. mug_003 (see `ddg objects list`)."""
    mesh: Path | None = None
    """A mesh file of your own (OBJ/STL/PLY/GLB), metres unless --scale says otherwise."""
    scale: float = 1.0
    """Scale applied to --mesh on load (e.g. 0.001 for a file in millimetres)."""
    mass: float = 0.15
    """Mass of a --mesh object, kg (library objects use their class's mass range)."""

    def load(self) -> tuple[ObjectModel, SceneConfig]:
        """The object and the scene configuration that goes with it."""
        from ddg._commands._target import user_object
        from ddg.objects import make_object
        from ddg.scene import SceneConfig

        if (self.object is None) == (self.mesh is None):
            raise ConfigError("give exactly one of --object ID or --mesh PATH")
        if self.object is not None:
            return make_object(self.object), SceneConfig()
        if not self.mass > 0:
            raise ConfigError(f"--mass must be > 0 kg; got {self.mass}")
        obj = user_object(self.mesh, self.scale)
        return obj, SceneConfig(mass_range=(self.mass, self.mass))
