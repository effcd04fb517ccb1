"""Picklable descriptions of a trial model, and the per-process cache that compiles them.

A :class:`SimModel` holds MuJoCo objects that do not cross process boundaries; worker processes
receive a :class:`ddg.scene.Scene` (a library object) or an :class:`ObjectRecipe` (any convex
parts) and build, compile and cache the model themselves.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import ConfigError, SimError
from ddg.sim._assembly import SimModel, build_model, model_for_scene

if TYPE_CHECKING:
    import trimesh

    from ddg.sim._config import TrialConfig

__all__ = ["ObjectRecipe", "resolve_target"]

_CACHE_SIZE = 32
_cache: OrderedDict[tuple[str, float], SimModel] = OrderedDict()


def _as_vertices(parts, what: str) -> tuple[np.ndarray, ...]:
    out = []
    for i, p in enumerate(parts):
        v = np.asarray(getattr(p, "vertices", p), dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ConfigError(f"{what} part {i} has vertices of shape {v.shape}; expected (V, 3)")
        out.append(v)
    return tuple(out)


@dataclass(frozen=True, eq=False)
class ObjectRecipe:
    """Everything needed to build a trial model, as plain arrays (picklable).

    Attributes:
        parts: convex parts' vertices, each (V_i, 3) m in the object frame.
        position: (3,) object frame origin in the world, m.
        quat_wxyz: (4,) object frame orientation in the world.
        mass: object mass, kg.
        friction: sliding friction (MuJoCo units).
        scale: uniform scale of parts and fixture.
        fixture_parts: convex parts of a static stand, each (V_i, 3) m in the object frame.
        hand: built-in hand name or spec path.
    """

    parts: tuple[np.ndarray, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    mass: float = 0.3
    friction: float = 1.0
    scale: float = 1.0
    fixture_parts: tuple[np.ndarray, ...] = ()
    hand: str = "dlr2"

    @classmethod
    def from_parts(
        cls,
        parts: list[trimesh.Trimesh] | list[np.ndarray],
        fixture_parts: list[trimesh.Trimesh] | list[np.ndarray] = (),
        **kwargs,
    ) -> ObjectRecipe:
        """A recipe from trimesh parts (or vertex arrays); other fields as keywords."""
        if len(parts) == 0:
            raise ConfigError("an object recipe needs at least one convex part")
        return cls(
            parts=_as_vertices(parts, "object"),
            fixture_parts=_as_vertices(fixture_parts, "fixture"),
            **kwargs,
        )

    @classmethod
    def for_object(cls, scene, obj, hand: str = "dlr2") -> ObjectRecipe:
        """The recipe of object ``obj`` (an ObjectModel: its convex parts and any stand) placed,
        weighed and scaled as ``scene`` says, with ``hand``: a library scene or a user's mesh."""
        return cls.from_parts(
            obj.convex_parts(), fixture_parts=list(obj.fixture_parts), position=scene.position,
            quat_wxyz=scene.quat_wxyz, mass=scene.mass, friction=scene.friction,
            scale=scene.scale, hand=hand,
        )  # fmt: skip

    @classmethod
    def from_mesh_file(cls, path: str | Path, **kwargs) -> ObjectRecipe:
        """A recipe from a mesh file (object frame: upright, base at z = 0, metres), decomposed
        into convex parts with ``ddg.objects.convex_parts`` (CoACD, cached)."""
        import trimesh

        from ddg.objects import convex_parts

        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"mesh file {str(path)!r} not found")
        try:
            mesh = trimesh.load(path, force="mesh")
        except Exception as exc:  # trimesh raises many kinds on a bad file
            raise ConfigError(f"cannot read mesh file {str(path)!r}: {exc}") from exc
        if len(mesh.vertices) < 4:
            raise ConfigError(f"mesh file {str(path)!r} has {len(mesh.vertices)} vertices")
        return cls.from_parts(convex_parts(mesh), **kwargs)

    @cached_property
    def key(self) -> str:
        """Content hash: equal recipes compile to the same model."""
        h = hashlib.sha256()
        for group in (self.parts, self.fixture_parts):
            h.update(str(len(group)).encode())
            for v in group:
                h.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())
        h.update(
            repr(
                (self.position, self.quat_wxyz, self.mass, self.friction, self.scale, self.hand)
            ).encode()
        )
        return h.hexdigest()

    def build(self, timestep: float = 0.002, support_hull: bool = True) -> SimModel:
        """Compile the model (uncached; see :func:`resolve_target` for the cached path)."""
        import trimesh

        from ddg.hands import load_hand

        def meshes(group):
            return [trimesh.Trimesh(vertices=v, process=False).convex_hull for v in group]

        return build_model(
            load_hand(self.hand),
            meshes(self.parts),
            np.asarray(self.position, dtype=np.float64),
            np.asarray(self.quat_wxyz, dtype=np.float64),
            mass=self.mass,
            friction=self.friction,
            scale=self.scale,
            fixture_parts=meshes(self.fixture_parts) or None,
            timestep=timestep,
            support_hull=support_hull,
        )


def resolve_target(target, config: TrialConfig) -> SimModel:
    """A SimModel for a SimModel (itself), a Scene or an ObjectRecipe (cached per process)."""
    if isinstance(target, SimModel):
        return target
    if isinstance(target, ObjectRecipe):
        key = (target.key, float(config.timestep), bool(config.support_hull))
        sm = _cache.get(key)
        if sm is None:
            sm = target.build(config.timestep, config.support_hull)
            _cache[key] = sm
            while len(_cache) > _CACHE_SIZE:
                _cache.popitem(last=False)
        else:
            _cache.move_to_end(key)
        return sm
    from ddg.scene import Scene

    if isinstance(target, Scene):
        return model_for_scene(target, config=config)
    raise SimError(
        "a trial target must be a Scene, an ObjectRecipe or a SimModel (from build_model); "
        f"got {type(target).__name__}"
    )
