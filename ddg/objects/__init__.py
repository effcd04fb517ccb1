"""The paper's 20 object classes as procedural generators, the 294-object library, convex parts.

Paper, section "Features and Constraints of the Virtual Environment". Every mesh is in metres in
the canonical frame: upright, z up, bottom at z = 0, footprint centred on the z axis (stand
classes: the stand's frame, see :class:`ObjectModel`). Masses (kg) come from the paper's mass
table, :data:`MASS_RANGES_KG`.
"""

from ddg.objects._classes import (
    CLASS_INFO,
    CLASSES,
    FULL_ROTATION_CLASSES,
    MASS_RANGES_KG,
    STAND_CLASSES,
    ClassInfo,
)
from ddg.objects._convex import DEFAULT_COACD_PARAMS, cache_root, convex_parts
from ddg.objects._library import ObjectLibrary
from ddg.objects._model import MAX_FACES, ObjectModel, canonicalize, generate, mesh_hash
from ddg.objects._repair import WRAP_OFFSET_M, RepairReport, repair_mesh, surface_deviation
from ddg.objects._specs import SPLITS, ObjectSpec, library_specs, make_object, seed_for
from ddg.objects._user import SUPPORTED_EXTENSIONS, load_user_mesh

__all__ = [
    "CLASSES",
    "CLASS_INFO",
    "DEFAULT_COACD_PARAMS",
    "FULL_ROTATION_CLASSES",
    "MASS_RANGES_KG",
    "MAX_FACES",
    "SPLITS",
    "STAND_CLASSES",
    "WRAP_OFFSET_M",
    "SUPPORTED_EXTENSIONS",
    "ClassInfo",
    "ObjectLibrary",
    "ObjectModel",
    "ObjectSpec",
    "RepairReport",
    "cache_root",
    "canonicalize",
    "convex_parts",
    "generate",
    "library_specs",
    "load_user_mesh",
    "make_object",
    "mesh_hash",
    "repair_mesh",
    "seed_for",
    "surface_deviation",
]
