"""What the Teach workspace demonstrates on: the open scene's object, any library scene's object,
or a mesh uploaded from the page.

A library scene (``OBJECT-SEED``, e.g. ``can_000-0``) is placed as the data generation places it
(``ddg.scene.scene_from_id``). An uploaded mesh (OBJ, STL, PLY, GLB, in metres, z up) stands on
the table at the world origin with the ``ddg propose --mesh`` defaults (0.15 kg, friction 1.0),
repaired into a solid by ``ddg.objects.load_user_mesh``; its bytes are written under
``<record dir>/uploads/`` by a name made of the file name's safe characters only, so nothing a
page sends reaches outside that folder.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import trimesh

from ddg.errors import ConfigError, DdgError

UPLOAD_MAX_BYTES = 50 * 2**20
"""Largest mesh file a page may upload."""


@dataclasses.dataclass(frozen=True, eq=False)
class TeachObject:
    """An object to demonstrate on: its scene (pose, mass, friction), model and placed mesh."""

    scene: object
    """The :class:`ddg.scene.Scene`."""
    obj: object | None
    """The :class:`ddg.objects.ObjectModel` (None for the open scene's: built when needed)."""
    mesh: trimesh.Trimesh
    """The object's mesh in the world frame."""
    source: str
    """"scene" (the open scene's object), "library" or "upload"."""

    @property
    def label(self) -> str:
        what = {"scene": "the open scene", "library": "library scene", "upload": "uploaded mesh"}
        return f"{what[self.source]} `{self.scene.scene_id}`"

    def model(self):
        """The ObjectModel."""
        from ddg.objects import make_object

        return self.obj if self.obj is not None else make_object(self.scene.object_id)

    def target(self, hand: str):
        """What ``ddg.sim.simulate`` runs a trial on, with ``hand`` (compiled once per process)."""
        from ddg.sim import ObjectRecipe, model_for_scene

        if self.source == "scene":
            return model_for_scene(self.scene, hand=hand)
        return ObjectRecipe.for_object(self.scene, self.obj, hand)

    @property
    def mesh_local(self) -> trimesh.Trimesh:
        """The mesh in the object's frame (as Replay poses it)."""
        import numpy as np

        return self.mesh.copy().apply_transform(np.linalg.inv(self.scene.T_world_object))


def library_object(scene_id: str) -> TeachObject:
    """The object of library scene ``scene_id``, placed as its scene says."""
    from ddg.objects import make_object
    from ddg.scene import parse_scene_id, scene_from_id

    scene_id = scene_id.strip()
    object_id, _ = parse_scene_id(scene_id)  # a malformed or unknown id is one SceneError
    scene, obj = scene_from_id(scene_id), make_object(object_id)
    return TeachObject(scene, obj, scene.place(obj.mesh), "library")


def safe_stem(name: str) -> str:
    """A file name's stem reduced to letters, digits, '_' and '-' (at most 48 of them)."""
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", Path(name).stem).strip("_")[:48]
    return stem or "mesh"


def uploaded_object(name: str, content: bytes, folder: Path) -> TeachObject:
    """An uploaded mesh file as an object on the table at the world origin."""
    from ddg._commands._target import SceneTarget
    from ddg.objects import SUPPORTED_EXTENSIONS

    suffix = Path(name).suffix.lower()
    if suffix not in SUPPORTED_EXTENSIONS:
        raise ConfigError(
            f"uploaded file {name!r}: expected a mesh ({', '.join(sorted(SUPPORTED_EXTENSIONS))})"
        )
    if len(content) > UPLOAD_MAX_BYTES:
        raise ConfigError(f"uploaded file {name!r} is {len(content) / 2**20:.0f} MiB; "
                          f"the limit is {UPLOAD_MAX_BYTES // 2**20} MiB")  # fmt: skip
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{safe_stem(name)}{suffix}"
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(content)
    tmp.replace(path)
    try:
        scene, obj = SceneTarget(mesh=path).resolve()  # ddg propose --mesh's placement
    except DdgError as exc:
        raise DdgError(f"uploaded file {name!r}: {exc}") from exc
    return TeachObject(scene, obj, scene.place(obj.mesh), "upload")
