"""ObjectModel, the canonical object frame, and :func:`generate` for one procedural instance."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
import trimesh
from shapely.geometry import MultiPoint

from ddg.errors import MeshError
from ddg.geometry import as_generator
from ddg.objects import _flat, _stand, _vessels
from ddg.objects._classes import CLASS_INFO, STAND_CLASSES, ClassInfo, check_class

MAX_FACES = 20_000
"""Upper bound on the face count of a generated mesh."""

_FOOTPRINT_TOL_M = 1e-3

_MAKERS = {
    "bottle": _vessels.make_bottle,
    "bowl": _vessels.make_bowl,
    "box": _flat.make_box,
    "can": _vessels.make_can,
    "cup": _vessels.make_cup,
    "fork": _flat.make_fork,
    "pan": _vessels.make_pan,
    "plate": _vessels.make_plate,
    "scissors": _flat.make_scissors,
    "shaker": _vessels.make_shaker,
    "spatula": _flat.make_spatula,
    "spoon": _flat.make_spoon,
    "teacup": _vessels.make_teacup,
    "teapot": _vessels.make_teapot,
    "jug": _vessels.make_jug,
    "knife": _flat.make_knife,
    "mug": _vessels.make_mug,
    "funnel": _vessels.make_funnel,
    "ball": _vessels.make_ball,
    "dustpan": _flat.make_dustpan,
}


def footprint_xy(mesh: trimesh.Trimesh, tol: float = _FOOTPRINT_TOL_M) -> np.ndarray:
    """(K, 2) xy of the vertices within ``tol`` (m) of the mesh's lowest point."""
    v = mesh.vertices
    return v[v[:, 2] <= v[:, 2].min() + tol, :2]


def canonicalize(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Move ``mesh`` (upright) so its bottom is at z = 0 and its footprint centred on the z axis.

    The footprint centre is the area centroid of the convex hull of the lowest vertices (within
    1 mm), or their mean when they are fewer than 3 or collinear (a ball's single lowest point).
    """
    fp = footprint_xy(mesh)
    hull = MultiPoint(fp).convex_hull if len(fp) >= 3 else None
    c = np.array(hull.centroid.coords[0]) if hull is not None and hull.area > 1e-10 else fp.mean(0)
    out = mesh.copy()
    out.apply_translation([-c[0], -c[1], -mesh.bounds[0, 2]])
    return out


def mesh_hash(*meshes: trimesh.Trimesh | None) -> str:
    """sha256 hex digest of the float64 vertex and int64 face bytes of the given meshes."""
    h = hashlib.sha256()
    for m in meshes:
        if m is None:
            h.update(b"none")
            continue
        h.update(np.ascontiguousarray(m.vertices, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(m.faces, dtype="<i8").tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """One object of the library (or an ad-hoc instance) in its canonical frame.

    Canonical frame (metres): upright, z up, the object's footprint centred on the z axis and its
    bottom at z = 0. For stand classes (:data:`~ddg.objects.STAND_CLASSES`) the frame is the
    stand's: the stand's bottom is at z = 0, its socket centred on the z axis, and ``mesh`` (the
    utensil) rests on the socket floor, so ``mesh.bounds[0, 2]`` is the floor height > 0.

    Attributes:
        object_id: e.g. ``"mug_007"`` (library) or ``"mug_s42"`` (ad hoc).
        cls: class name, one of :data:`~ddg.objects.CLASSES`.
        split: ``"train"``, ``"val"``, ``"test"`` or ``"adhoc"``.
        mesh: the graspable free body, watertight, outward winding.
        fixture: the static stand for stand classes, else None.
        fixture_parts: the stand as convex boxes (empty when there is no stand).
        seed: the seed the instance was generated from (None for loaded user meshes).
    """

    object_id: str
    cls: str
    split: str
    mesh: trimesh.Trimesh
    fixture: trimesh.Trimesh | None = None
    fixture_parts: tuple[trimesh.Trimesh, ...] = ()
    seed: int | None = None

    @property
    def info(self) -> ClassInfo:
        """The per-class facts (mass range, size range, counts)."""
        return CLASS_INFO[self.cls]

    @property
    def mass_range_kg(self) -> tuple[float, float]:
        """(min, max) mass in kg from the paper's mass table."""
        return CLASS_INFO[self.cls].mass_range_kg

    @property
    def extents(self) -> np.ndarray:
        """(3,) axis-aligned extents of ``mesh`` in m."""
        return self.mesh.extents

    @property
    def height(self) -> float:
        """Height in m of the mesh's top above z = 0 (the table, or the stand's bottom)."""
        return float(self.mesh.bounds[1, 2])

    @property
    def max_extent(self) -> float:
        """Largest axis-aligned extent of ``mesh`` in m."""
        return float(self.mesh.extents.max())

    @property
    def max_width(self) -> float:
        """Largest horizontal (xy) distance across ``mesh`` in m (diameter of its xy hull)."""
        xy = self.mesh.vertices[:, :2]
        hull = MultiPoint(xy).convex_hull
        pts = np.asarray(hull.exterior.coords) if hull.geom_type == "Polygon" else xy
        d = pts[:, None, :] - pts[None, :, :]
        return float(np.sqrt((d**2).sum(-1)).max())

    @property
    def footprint_radius(self) -> float:
        """Largest distance in m from the z axis of the lowest vertices (within 1 mm)."""
        m = self.fixture if self.fixture is not None else self.mesh
        return float(np.linalg.norm(footprint_xy(m), axis=1).max())

    @property
    def volume(self) -> float:
        """Volume of ``mesh`` in m^3."""
        return float(self.mesh.volume)

    @property
    def content_hash(self) -> str:
        """sha256 of the mesh and fixture vertex/face bytes (see :func:`mesh_hash`)."""
        return mesh_hash(self.mesh, self.fixture)

    def convex_parts(self, cache_dir=None, **params) -> list[trimesh.Trimesh]:
        """Convex parts of ``mesh`` (CoACD, cached); see :func:`ddg.objects.convex_parts`."""
        from ddg.objects._convex import convex_parts

        return convex_parts(self.mesh, cache_dir=cache_dir, **params)


def _check(mesh: trimesh.Trimesh, what: str) -> None:
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise MeshError(f"generated {what} is not a closed, outward-wound solid")
    if len(mesh.faces) > MAX_FACES:
        raise MeshError(f"generated {what} has {len(mesh.faces)} faces; expected <= {MAX_FACES}")


def generate(
    cls: str,
    seed: int | np.random.Generator | None,
    object_id: str | None = None,
    split: str = "adhoc",
) -> ObjectModel:
    """Generate one instance of class ``cls`` from ``seed`` (the same seed, the same bytes).

    Returns an :class:`ObjectModel` in the canonical frame with id ``f"{cls}_s{seed}"`` unless
    ``object_id`` is given. Unknown ``cls`` raises ConfigError listing the known classes.
    """
    check_class(cls)
    rng = as_generator(seed)
    raw = _MAKERS[cls](rng)
    if object_id is None:
        object_id = f"{cls}_s{seed}" if isinstance(seed, int | np.integer) else f"{cls}_adhoc"
    fixture, parts = None, ()
    if cls in STAND_CLASSES:
        raw = canonicalize(raw)
        mesh, fixture, parts = _stand.place_in_stand(raw, rng)
        _check(fixture, f"{cls} stand")
    else:
        mesh = canonicalize(raw)
    _check(mesh, f"{cls} mesh ({object_id})")
    s = int(seed) if isinstance(seed, int | np.integer) else None
    return ObjectModel(object_id, cls, split, mesh, fixture, tuple(parts), s)
