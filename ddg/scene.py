"""A scene: one object instance on the table with its randomised physical parameters.

Domain randomisation follows the paper's section "Features and Constraints of the Virtual
Environment": scale U[0.9, 1.1] "while remaining within the grasp aperture of the hand", mass
uniform in the class range (Table "Mass ranges"), friction U[0.5, 1] in MuJoCo units, a canonical
upright pose rotated about the gravity axis (a turntable), and for mugs and cups a fully random
3-D rotation.

Reading of "fully random rotation": an object dropped in a random orientation comes to rest on
one of its stable poses, so we sample a stable pose with the probability trimesh's quasi-static
drop analysis (``compute_stable_poses``) gives it, then a uniform yaw. Upright classes rest on
their designed base (the generators put the bottom at z = 0), so they only get the yaw.

Reading of "within the grasp aperture": the scale's upper bound shrinks so that the object's
narrowest footprint width stays at or below the hand's aperture (never below 0.9); objects that
are larger everywhere (teapots, jugs) are grasped by their handles, as the paper notes.

Frames: the object frame is the generator's canonical frame (upright, base at z = 0, centred on
the z axis); ``T_world_object`` places the *scaled* object, so a point p_obj of the unscaled mesh
is at ``T_world_object @ (scale * p_obj)`` in the world.
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import TYPE_CHECKING

import numpy as np

from ddg.errors import SceneError, known
from ddg.geometry import as_generator, pose_to_matrix, quat_canonical, quat_multiply, quat_to_matrix

if TYPE_CHECKING:
    import trimesh

    from ddg.objects import ObjectModel

__all__ = [
    "FRICTION_RANGE",
    "SCALE_RANGE",
    "Scene",
    "SceneConfig",
    "parse_scene_id",
    "sample_scene",
    "scene_from_id",
    "scene_seed",
]

SCALE_RANGE = (0.9, 1.1)
FRICTION_RANGE = (0.5, 1.0)


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Domain randomisation of a scene; defaults are the paper's."""

    scale_range: tuple[float, float] = SCALE_RANGE
    """Uniform scale factor range (paper: [0.9, 1.1])."""
    friction_range: tuple[float, float] = FRICTION_RANGE
    """Uniform sliding friction range, MuJoCo units (paper: [0.5, 1])."""
    hand_aperture: float = 0.16
    """Widest object the hand can enclose, metres (DLR/HIT-II-like hand, fingers spread)."""
    xy_range: float = 0.03
    """Half-width of the uniform object placement square around the table centre, metres."""
    mass_range: tuple[float, float] | None = None
    """Override of the class mass range, kg (needed for a user's mesh, which has no class)."""

    def __post_init__(self) -> None:
        lo, hi = self.scale_range
        if not 0 < lo <= hi:
            raise SceneError(f"scale_range must satisfy 0 < lo <= hi; got {self.scale_range}")
        lo, hi = self.friction_range
        if not 0 < lo <= hi:
            raise SceneError(f"friction_range must satisfy 0 < lo <= hi; got {self.friction_range}")
        if self.hand_aperture <= 0:
            raise SceneError(f"hand_aperture must be > 0 m; got {self.hand_aperture}")
        if self.mass_range is not None and not 0 < self.mass_range[0] <= self.mass_range[1]:
            raise SceneError(f"mass_range must satisfy 0 < lo <= hi kg; got {self.mass_range}")
        if self.xy_range < 0:
            raise SceneError(f"xy_range must be >= 0 m; got {self.xy_range}")


@dataclasses.dataclass(frozen=True)
class Scene:
    """One object instance on the table. Units: metres, kilograms; quaternion wxyz."""

    scene_id: str
    object_id: str
    cls: str
    split: str
    position: tuple[float, float, float]
    """Object frame origin in the world, metres."""
    quat_wxyz: tuple[float, float, float, float]
    """Object frame orientation in the world."""
    scale: float
    mass: float
    """Object mass, kg."""
    friction: float
    seed: int

    @property
    def T_world_object(self) -> np.ndarray:
        """(4, 4) pose of the (scaled) object frame in the world."""
        return pose_to_matrix(np.asarray(self.position), np.asarray(self.quat_wxyz))

    def place(self, mesh: trimesh.Trimesh) -> trimesh.Trimesh:
        """A copy of an object-frame mesh (object, fixture, part) scaled and posed in the world."""
        out = mesh.copy()
        out.apply_scale(self.scale)
        out.apply_transform(self.T_world_object)
        return out

    def to_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        """Inverse of :meth:`to_dict`; unknown or missing keys are a SceneError naming them."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        missing = names - set(d)
        if unknown or missing:
            raise SceneError(
                f"scene record has unknown keys {sorted(unknown)} / missing keys {sorted(missing)}"
            )
        return cls(
            **{
                **d,
                "position": tuple(float(v) for v in d["position"]),
                "quat_wxyz": tuple(float(v) for v in d["quat_wxyz"]),
            }
        )


def scene_seed(object_id: str, index: int) -> int:
    """A deterministic 63-bit seed for the ``index``-th scene of an object."""
    h = hashlib.sha256(f"{object_id}/{index}".encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def _scale_bounds(obj: ObjectModel, config: SceneConfig) -> tuple[float, float]:
    lo, hi = config.scale_range
    ext = obj.mesh.extents
    narrowest = float(min(ext[0], ext[1]))
    if narrowest * hi > config.hand_aperture:
        hi = max(lo, config.hand_aperture / narrowest)
    return lo, hi


def _resting_quat(obj: ObjectModel, rng: np.random.Generator) -> np.ndarray:
    """Orientation before yaw: identity for upright classes, a sampled stable pose otherwise."""
    from ddg.objects import FULL_ROTATION_CLASSES

    if obj.cls not in FULL_ROTATION_CLASSES or obj.fixture is not None:
        return np.array([1.0, 0.0, 0.0, 0.0])
    rotations, probs = _stable_poses(obj.mesh)
    if len(rotations) == 0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return rotations[rng.choice(len(rotations), p=probs)]


_STABLE_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def _stable_poses(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """(K, 4) wxyz resting orientations of a mesh and their (K,) probabilities, cached by content.

    trimesh's quasi-static analysis on the convex hull with the true centre of mass; with no
    perturbation of the centre of mass (sigma = 0) one pass is exact, so n_samples = 1.
    """
    import trimesh.poses

    from ddg.geometry import matrix_to_quat
    from ddg.objects import mesh_hash

    key = mesh_hash(mesh)
    if key not in _STABLE_CACHE:
        transforms, probs = trimesh.poses.compute_stable_poses(
            mesh.convex_hull, center_mass=mesh.center_mass, n_samples=1, threshold=0.0, sigma=0.0
        )
        probs = np.asarray(probs, dtype=np.float64)
        quats = matrix_to_quat(np.asarray(transforms).reshape(-1, 4, 4)[:, :3, :3])
        _STABLE_CACHE[key] = (quats, probs / probs.sum() if len(probs) else probs)
    return _STABLE_CACHE[key]


def sample_scene(
    obj: ObjectModel,
    seed: int,
    config: SceneConfig | None = None,
    scene_id: str | None = None,
) -> Scene:
    """Sample a scene of ``obj`` with the paper's domain randomisation; same seed, same scene.

    The object rests on the table (its lowest point at z = 0) at a small random xy offset.
    """
    from ddg.objects import MASS_RANGES_KG

    config = config or SceneConfig()
    if seed < 0:
        raise SceneError(f"seed must be a non-negative integer; got {seed}")
    rng = as_generator(seed)
    s_lo, s_hi = _scale_bounds(obj, config)
    scale = float(rng.uniform(s_lo, s_hi))
    if config.mass_range is not None:
        m_lo, m_hi = config.mass_range
    elif obj.cls in MASS_RANGES_KG:
        m_lo, m_hi = MASS_RANGES_KG[obj.cls]
    else:
        raise SceneError(
            f"object {obj.object_id} has class {obj.cls!r} with no mass range; "
            f"give SceneConfig(mass_range=...) (known classes: {known(MASS_RANGES_KG)})"
        )
    mass = float(rng.uniform(m_lo, m_hi))
    friction = float(rng.uniform(*config.friction_range))
    q_rest = _resting_quat(obj, rng)
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    q_yaw = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    q = quat_canonical(quat_multiply(q_yaw, q_rest))
    xy = rng.uniform(-config.xy_range, config.xy_range, size=2)
    # Rest the lowest point of the rotated, scaled mesh (or its stand) on the table, and centre
    # its footprint on the sampled xy (a tipped-over mug's origin is off its footprint centre).
    verts = obj.mesh.vertices if obj.fixture is None else obj.fixture.vertices
    v_world = (scale * np.asarray(verts)) @ quat_to_matrix(q).T
    centre = 0.5 * (v_world.min(axis=0) + v_world.max(axis=0))
    position = (float(xy[0] - centre[0]), float(xy[1] - centre[1]), float(-v_world[:, 2].min()))
    return Scene(
        scene_id=scene_id or f"{obj.object_id}-{seed}",
        object_id=obj.object_id,
        cls=obj.cls,
        split=obj.split,
        position=position,
        quat_wxyz=tuple(float(v) for v in q),
        scale=scale,
        mass=mass,
        friction=friction,
        seed=int(seed),
    )


def parse_scene_id(scene_id: str) -> tuple[str, int]:
    """``"mug_007-42"`` → ``("mug_007", 42)``: a library scene id is its object id and seed."""
    object_id, sep, seed = scene_id.rpartition("-")
    if not sep or not object_id or not seed.isdigit():
        raise SceneError(
            f"scene id {scene_id!r} is not of the form OBJECT-SEED (e.g. mug_007-42); "
            "see `ddg objects list` for object ids"
        )
    return object_id, int(seed)


def scene_from_id(scene_id: str, config: SceneConfig | None = None) -> Scene:
    """Re-create a library scene from its id (object id + seed), bit for bit."""
    from ddg.objects import make_object

    object_id, seed = parse_scene_id(scene_id)
    return sample_scene(make_object(object_id), seed, config, scene_id=scene_id)
