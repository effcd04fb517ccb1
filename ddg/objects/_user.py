"""A user's own mesh: load, check units, repair if needed, put into the canonical frame."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from pathlib import Path

import trimesh

from ddg.errors import ConfigError, MeshError
from ddg.objects._model import canonicalize
from ddg.objects._repair import repair_mesh

SUPPORTED_EXTENSIONS: tuple[str, ...] = (".obj", ".stl", ".ply", ".glb")
"""Mesh file types :func:`load_user_mesh` reads."""
_SUPPORTED = ", ".join(SUPPORTED_EXTENSIONS)

EXTENT_RANGE_M = (0.01, 0.5)
"""Allowed largest extent (m) of a user mesh after scaling: graspable by a ~0.15 m hand."""


def _unit_hint(extent: float, scale: float) -> str:
    # a kitchen object is 0.05-0.3 m: thousands of units means mm, tens means cm
    if extent >= 20.0:
        return f" — is the file in millimetres? try --scale {0.001 * scale:g}"
    if extent >= 1.0:
        return f" — is the file in centimetres? try --scale {0.01 * scale:g}"
    if extent > EXTENT_RANGE_M[1]:
        return " — too large for a hand of about 0.15 m aperture; check the units or pass --scale"
    return " — too small; check the file's units and pass --scale"


def _fmt(x: float) -> str:
    return f"{x:.1f}" if x >= 1.0 else f"{x:.4g}"


def _stderr(line: str) -> None:
    print(f"ddg: note: {line}", file=sys.stderr)


def load_user_mesh(
    path: str | os.PathLike, scale: float = 1.0, notify: Callable[[str], None] | None = None
) -> trimesh.Trimesh:
    """Load a mesh file (OBJ, STL, PLY, GLB; a GLB scene is concatenated) for use as an object.

    ``scale`` multiplies the coordinates (e.g. 0.001 for a file in millimetres). The result is
    watertight, outward-wound, in metres, upright as in the file (z up), bottom at z = 0 and its
    footprint centred on the z axis. A mesh that is not a closed solid (open bottom, duplicated
    seams, flipped faces, several shells, a scan's holes) is repaired by
    :func:`ddg.objects.repair_mesh`, and ``notify`` (default: one line on stderr) is told what was
    done and how far the surface moved. Raises MeshError for a missing or unreadable file, an
    unsupported extension, a largest extent outside 0.01-0.5 m, or a mesh that cannot be made a
    solid (no triangles, flat).
    """
    p = Path(path)
    if not p.exists():
        raise MeshError(f"mesh file not found: {p}")
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise MeshError(
            f"unsupported mesh file {p} ({ext or 'no extension'}); supported: {_SUPPORTED}"
        )
    if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
        raise ConfigError(f"scale must be a positive finite number, got {scale!r}")
    try:
        loaded = trimesh.load(p, force=None)
    except Exception as e:  # noqa: BLE001 - any parser failure means an unreadable file
        raise MeshError(f"could not read mesh file {p}: {e}; supported: {_SUPPORTED}") from e
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geoms) if geoms else None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"mesh file {p} holds no triangles")
    mesh = loaded.copy()
    mesh.apply_scale(scale)
    extent = float(mesh.extents.max())
    lo, hi = EXTENT_RANGE_M
    if not lo <= extent <= hi:
        raise MeshError(
            f"mesh {p}: largest extent {_fmt(extent)} m; expected {lo}–{hi} m"
            + _unit_hint(extent, scale)
        )
    mesh, report = repair_mesh(mesh, name=str(p))
    if report.changed:
        (notify or _stderr)(report.notice(p.name))
    return canonicalize(mesh)
