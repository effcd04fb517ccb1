"""Assembling a trial model with MjSpec: table, object (convex parts), optional stand, hand.

Solver choices (why, in one line each):
- elliptic friction cones: a grasp is held by friction, and elliptic cones model the Coulomb cone
  without the pyramidal approximation's anisotropy;
- impratio 10: frictional constraints 10× stiffer than normal ones, so objects do not creep out
  of a firm grasp (MuJoCo's recommendation for manipulation with elliptic cones);
- Newton solver, 50 iterations: converges in a few iterations on models this small;
- sparse constraint Jacobian (``TrialConfig.jacobian``, set per trial): MuJoCo's "auto" picks
  dense below 60 dofs (ours: 32), but each contact row touches few of them; on GM1 grasps of
  test scenes sparse ran about 1.2× faster at the same outcomes (``benchmarks/bench_sim.py``);
- no noslip pass: it costs as much as the main solve, and impratio already stops the creep;
- object geoms get contact priority 1 over the hand's 0, so hand–object contacts use the
  *object's* friction (the scene's randomised, unobservable parameter) and condim 4 (torsional
  friction, needed to resist a held object spinning about the contact normal);
- the table and the stand get priority 2: they are surfaces of their own (friction
  ``TABLE_FRICTION``), so a slippery object is not also on ice while the fingers close on it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ddg.errors import SimError
from ddg.sim._config import TrialConfig

if TYPE_CHECKING:
    import trimesh

    from ddg.hands import Hand
    from ddg.hands._mjcf import HandIds
    from ddg.scene import Scene

__all__ = ["SimModel", "build_model", "model_for_scene"]

TABLE_HALF_SIZE = (0.6, 0.6, 0.025)
"""Table box half extents, m; its top face is the plane z = 0."""
TABLE_FRICTION = 0.8
"""Sliding friction of the table and of a stand (a wooden top; MuJoCo units)."""
TORSIONAL_PER_FRICTION = 0.005
"""Torsional friction per unit of sliding friction, m (a ~5 mm contact patch)."""


@dataclass
class SimModel:
    """A compiled trial model and the indices a trial needs.

    Attributes:
        model: the compiled MjModel.
        data: an MjData reused (after reset) by every trial on this model in this process.
        hand: the hand the model was built with.
        ids: the hand's indices in ``model`` (:class:`ddg.hands.HandIds`).
        object_body: body id of the free object.
        object_qpos: qpos address of the object's free joint (7 numbers: pos m, quat wxyz).
        object_dof: dof address of the object's free joint (6 numbers).
        table_geom: geom id of the table box.
        object_geom_mask: (ngeom,) bool, True for the object's geoms.
        geom_link: (ngeom,) int, index into ``hand.links`` for the hand's link geoms, else -1.
        hand_geom_mask: (ngeom,) bool, True for every geom of the hand.
        scene: the scene the model was built for (None for a hand-made model).
        timestep: physics step of the model, s.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    hand: Hand
    ids: HandIds
    object_body: int
    object_qpos: int
    object_dof: int
    table_geom: int
    object_geom_mask: np.ndarray
    geom_link: np.ndarray
    hand_geom_mask: np.ndarray
    scene: Scene | None = None
    timestep: float = 0.002

    @property
    def object_rest_pose(self) -> np.ndarray:
        """(7,) the object's initial pose (position m, quat wxyz) in the world."""
        return self.model.qpos0[self.object_qpos : self.object_qpos + 7].copy()


def _add_convex_geoms(
    spec: mujoco.MjSpec,
    body,
    parts: list[trimesh.Trimesh],
    name: str,
    scale: float,
    friction: float,
    masses: np.ndarray | None,
    rgba: tuple[float, float, float, float],
    priority: int,
) -> None:
    for i, part in enumerate(parts):
        verts = np.asarray(part.vertices, dtype=np.float64) * scale
        if len(verts) < 4 or np.linalg.matrix_rank(verts - verts.mean(0), tol=1e-9) < 3:
            raise SimError(
                f"convex part {i} of {name!r} has {len(verts)} vertices spanning less than 3-D; "
                "expected a solid convex part"
            )
        mesh = spec.add_mesh(name=f"{name}/part{i}")
        mesh.uservert = verts.ravel().tolist()
        geom = body.add_geom(
            name=f"{name}/part{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh.name,
            friction=[friction, TORSIONAL_PER_FRICTION * friction, 0.0001],
            condim=4,
            priority=priority,
            rgba=list(rgba),
        )
        if masses is not None:
            geom.mass = float(masses[i])


_SUPPORT_BIT = 2
"""contype/conaffinity bit of the support hull and its plane (every other geom has bit 1)."""


def _add_support_hull(spec: mujoco.MjSpec, body, parts: list, scale: float) -> None:
    """The object's contact with the table top: its convex hull against a plane at z = 0.

    A rigid body touches a flat support only through its convex hull (no point of the hull lies
    lower than the lowest vertex, and the plane cannot enter a concavity), so the hull meets
    the table top exactly where the parts do. MuJoCo gives a mesh on a plane up to 4 contacts
    spread over the footprint; the parts against the box gave one per touching part (a shell's
    wedges: about 28 contacts at rest, over 100 constraint rows). The parts stop colliding with
    the world body (the table box; the hand still collides with it), the hull and the plane
    collide only with each other (bit ``_SUPPORT_BIT``); the hull is massless and invisible.
    MuJoCo's plane is unbounded: an object pushed past the table's edge (0.6 m from its centre)
    would not fall, where the box would let it; an approach (at most 1 s at 0.4 m/s) cannot push
    an object that far.
    """
    import trimesh

    verts = np.concatenate([np.asarray(p.vertices, dtype=np.float64) for p in parts]) * scale
    hull = trimesh.Trimesh(vertices=verts).convex_hull
    mesh = spec.add_mesh(name="object/support_hull")
    mesh.uservert = np.asarray(hull.vertices, dtype=np.float64).ravel().tolist()
    body.add_geom(
        name="object/support_hull",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh.name,
        friction=[TABLE_FRICTION, 0.005, 0.0001],
        condim=4,
        contype=_SUPPORT_BIT,
        conaffinity=_SUPPORT_BIT,
        mass=0.0,
        group=3,
        rgba=[0.0, 0.0, 0.0, 0.0],
    )
    floor = spec.worldbody.add_body(name="support_floor")
    floor.add_geom(
        name="support_floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[TABLE_HALF_SIZE[0], TABLE_HALF_SIZE[1], 0.01],
        friction=[TABLE_FRICTION, 0.005, 0.0001],
        condim=4,
        priority=2,
        contype=_SUPPORT_BIT,
        conaffinity=_SUPPORT_BIT,
        group=3,
        rgba=[0.0, 0.0, 0.0, 0.0],
    )
    spec.add_exclude(bodyname1="world", bodyname2="object")


def _part_masses(parts: list[trimesh.Trimesh], scale: float, mass: float) -> np.ndarray:
    """Mass of each part, kg: ``mass`` shared out by convex-hull volume."""
    vols = np.array([abs(p.convex_hull.volume) for p in parts]) * scale**3
    if not np.all(np.isfinite(vols)) or vols.sum() <= 0:
        raise SimError(f"convex parts have no volume (volumes {vols}); expected solid parts")
    return mass * vols / vols.sum()


def build_model(
    hand: Hand,
    parts: list[trimesh.Trimesh],
    position: np.ndarray,
    quat_wxyz: np.ndarray,
    mass: float,
    friction: float,
    scale: float = 1.0,
    fixture_parts: list[trimesh.Trimesh] | None = None,
    timestep: float = 0.002,
    scene: Scene | None = None,
    support_hull: bool = True,
) -> SimModel:
    """Assemble and compile a trial model.

    Args:
        hand: the hand (``ddg.hands.load_hand(...)``).
        parts: convex parts of the object, in the (unscaled) object frame, metres.
        position: (3,) object frame origin in the world, m.
        quat_wxyz: (4,) object frame orientation in the world.
        mass: object mass, kg, shared over the parts by volume.
        friction: sliding friction of the object (MuJoCo units); torsional scales with it.
        scale: uniform scale applied to the parts (and the fixture).
        fixture_parts: convex parts of a static stand in the object frame, or None.
        timestep: physics step, s (original simulator: 0.002).
        scene: the scene these values came from, kept for reference.
        support_hull: the object rests on the table through one convex hull of all its parts
            against a plane at the table top (up to 4 contacts) instead of through every part
            against the table box (False; see ``_add_support_hull``). A trial on this model
            uses the model's setting, whatever its ``TrialConfig.support_hull``.
    """
    position = np.asarray(position, dtype=np.float64)
    quat_wxyz = np.asarray(quat_wxyz, dtype=np.float64)
    if position.shape != (3,) or quat_wxyz.shape != (4,):
        raise SimError(
            f"object pose must be position (3,) and quat_wxyz (4,); got {position.shape} and "
            f"{quat_wxyz.shape}"
        )
    if not parts:
        raise SimError("the object has no convex parts; expected at least one")
    if not (mass > 0 and friction > 0 and scale > 0):
        raise SimError(
            f"mass, friction and scale must be > 0; got mass={mass} kg, friction={friction}, "
            f"scale={scale}"
        )
    quat_wxyz = quat_wxyz / np.linalg.norm(quat_wxyz)
    spec = mujoco.MjSpec()
    spec.modelname = "ddg_trial"
    opt = spec.option
    opt.timestep = timestep
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.impratio = 10.0
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = 50
    opt.ls_iterations = 20
    opt.jacobian = mujoco.mjtJacobian.mjJAC_SPARSE
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_HALF_SIZE),
        pos=[0.0, 0.0, -TABLE_HALF_SIZE[2]],
        friction=[TABLE_FRICTION, 0.005, 0.0001],
        condim=4,
        priority=2,
        rgba=[0.75, 0.65, 0.5, 1.0],
    )
    spec.worldbody.add_light(pos=[0.0, 0.0, 2.0], dir=[0.0, 0.0, -1.0])
    if fixture_parts:
        stand = spec.worldbody.add_body(
            name="fixture", pos=position.tolist(), quat=quat_wxyz.tolist()
        )
        _add_convex_geoms(
            spec,
            stand,
            fixture_parts,
            "fixture",
            scale,
            TABLE_FRICTION,
            None,
            (0.3, 0.3, 0.35, 1),
            2,
        )
    obj = spec.worldbody.add_body(name="object", pos=position.tolist(), quat=quat_wxyz.tolist())
    obj.add_freejoint(name="object")
    masses = _part_masses(parts, scale, mass)
    _add_convex_geoms(spec, obj, parts, "object", scale, friction, masses, (0.2, 0.5, 0.8, 1), 1)
    if support_hull:
        _add_support_hull(spec, obj, parts, scale)
    handles = hand.attach(spec, prefix="hand/")
    try:
        model = spec.compile()
    except Exception as exc:  # MuJoCo reports compile problems as ValueError
        raise SimError(f"cannot compile the trial model: {exc}") from exc
    ids = handles.ids(model)
    ngeom = model.ngeom
    obj_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    jnt = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "object")
    geom_link = np.full(ngeom, -1, dtype=np.int64)
    for li, geoms in enumerate(ids.link_geom_ids):
        geom_link[geoms] = li
    hand_mask = np.zeros(ngeom, dtype=bool)
    hand_mask[ids.geom_ids] = True
    return SimModel(
        model=model,
        data=mujoco.MjData(model),
        hand=hand,
        ids=ids,
        object_body=obj_id,
        object_qpos=int(model.jnt_qposadr[jnt]),
        object_dof=int(model.jnt_dofadr[jnt]),
        table_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table"),
        object_geom_mask=(model.geom_bodyid == obj_id) & (model.geom_contype != _SUPPORT_BIT),
        geom_link=geom_link,
        hand_geom_mask=hand_mask,
        scene=scene,
        timestep=timestep,
    )


@functools.lru_cache(maxsize=32)
def _cached_model(scene: Scene, hand_name: str, timestep: float, support_hull: bool) -> SimModel:
    from ddg.hands import load_hand
    from ddg.objects import make_object

    obj = make_object(scene.object_id)
    fixture = obj.fixture_parts or None
    return build_model(
        load_hand(hand_name),
        obj.convex_parts(),
        np.asarray(scene.position),
        np.asarray(scene.quat_wxyz),
        mass=scene.mass,
        friction=scene.friction,
        scale=scene.scale,
        fixture_parts=list(fixture) if fixture is not None else None,
        timestep=timestep,
        scene=scene,
        support_hull=support_hull,
    )


def model_for_scene(
    scene: Scene, hand: str = "dlr2", config: TrialConfig | None = None
) -> SimModel:
    """The compiled model of a library scene, cached per process (32 most recent scenes).

    Builds the object with ``ddg.objects.make_object(scene.object_id)`` and its convex parts with
    ``ObjectModel.convex_parts`` (CoACD, cached on disk); a stand comes from ``fixture_parts``.
    """
    config = config or TrialConfig()
    return _cached_model(scene, hand, float(config.timestep), bool(config.support_hull))
