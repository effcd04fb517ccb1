"""Approximate convex decomposition with CoACD, cached on disk by content hash.

MuJoCo collides convex geoms only, so every object is split into convex parts (the paper used
V-HACD and got 2 to 120 parts, section "Features and Constraints of the Virtual Environment";
ddg uses CoACD). Cache layout: ``<cache>/convex/<sha256>.npz`` with arrays ``v<i>`` (Ni, 3)
float64 and ``f<i>`` (Mi, 3) int64 per part; the key hashes the vertex and face bytes, the
CoACD parameters and the CoACD version. Writes go to a temporary file and are moved into place
with :func:`os.replace`, so an interrupted run never leaves a half-written entry; an unreadable
entry is recomputed and overwritten.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from shapely.geometry import Polygon

from ddg.errors import ConfigError, MeshError, known

DEFAULT_COACD_PARAMS: dict[str, object] = {
    "threshold": 0.04,
    "max_convex_hull": 60,
    "presplit": -1,
    "preprocess_mode": "off",
    "resolution": 400,
    "mcts_iterations": 15,
    "mcts_nodes": 8,
    "mcts_max_depth": 1,
    "max_ch_vertex": 128,
    "seed": 0,
}
"""Decomposition settings (CoACD's own names, plus ``presplit``).

``presplit`` cuts the mesh into that many wedges about the z axis before CoACD runs on each
(connected piece of each) wedge; -1 chooses 12 for thin-walled shapes (volume below 30 % of the
convex hull's: bowls, cups, mugs, pans, jugs, funnels) and 0 otherwise. On such shells CoACD
alone took 20-60 s and filled the cavities (hull volume about 2x the mesh's); wedges take
1-5 s and about 1.2-1.6x. ``max_convex_hull`` bounds the total part count (split evenly over
wedges). The generated meshes are manifold, so CoACD's remeshing preprocess is off; the light
MCTS settings keep a decomposition at a few seconds; ``seed`` makes it repeatable."""

PRESPLIT_WEDGES = 12
"""Wedges used by ``presplit=-1`` on thin-walled shapes."""

_SHELL_SOLIDITY = 0.3
_SEED_TRIES = 4
_COACD_KEYS = (
    "threshold",
    "max_convex_hull",
    "preprocess_mode",
    "resolution",
    "mcts_iterations",
    "mcts_nodes",
    "mcts_max_depth",
    "max_ch_vertex",
    "seed",
)


def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache directory: ``cache_dir``, else ``$DDG_CACHE``, else ``~/.cache/ddg``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("DDG_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "ddg"


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and :func:`os.replace`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def parts_to_npz(parts: list[trimesh.Trimesh], prefix: str = "") -> dict[str, np.ndarray]:
    """Arrays ``{prefix}v<i>`` / ``{prefix}f<i>`` for a list of meshes."""
    out = {}
    for i, p in enumerate(parts):
        out[f"{prefix}v{i}"] = np.asarray(p.vertices, dtype=np.float64)
        out[f"{prefix}f{i}"] = np.asarray(p.faces, dtype=np.int64)
    return out


def parts_from_npz(data, prefix: str = "") -> list[trimesh.Trimesh]:
    """Inverse of :func:`parts_to_npz` (the meshes come back exactly, not reprocessed)."""
    n = sum(1 for k in data.files if k.startswith(f"{prefix}v") and k[len(prefix) + 1 :].isdigit())
    return [
        trimesh.Trimesh(data[f"{prefix}v{i}"], data[f"{prefix}f{i}"], process=False)
        for i in range(n)
    ]


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """The bytes of an uncompressed ``.npz`` holding ``arrays``."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _params(overrides: dict) -> dict:
    bad = set(overrides) - set(DEFAULT_COACD_PARAMS)
    if bad:
        raise ConfigError(
            f"unknown CoACD parameter(s) {known(bad)}; known: {known(DEFAULT_COACD_PARAMS)}"
        )
    return {**DEFAULT_COACD_PARAMS, **overrides}


def cache_key(mesh: trimesh.Trimesh, params: dict) -> str:
    """sha256 of the mesh's vertex/face bytes, the CoACD parameters and the CoACD version."""
    import coacd

    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    h.update(json.dumps(params, sort_keys=True).encode())
    h.update(str(getattr(coacd, "__version__", "")).encode())
    return h.hexdigest()


_CHILD = """
import json, sys
import numpy as np
import coacd
coacd.set_log_level("error")
a = np.load(sys.argv[1])
out = coacd.run_coacd(coacd.Mesh(a["v"], a["f"]), **json.loads(sys.argv[3]))
np.savez(sys.argv[2], *[np.asarray(pv, dtype=np.float64) for pv, _ in out])
"""


def _coacd_isolated(mesh: trimesh.Trimesh, kw: dict, timeout_s: float = 20.0) -> list[np.ndarray]:
    """Run CoACD in a fresh interpreter: it can abort() on odd inputs, which must not kill us.

    A fresh process (about 0.1 s to start), not a fork: a fork of a process whose torch or OpenMP
    thread pool is running deadlocks in the child, and a spawn context would re-import the
    caller's main module.
    """
    with tempfile.TemporaryDirectory(prefix="ddg-coacd-") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, v=np.asarray(mesh.vertices, np.float64), f=np.asarray(mesh.faces, np.int64))
        try:
            argv = [sys.executable, "-c", _CHILD, str(src), str(dst), json.dumps(kw)]
            proc = subprocess.run(argv, capture_output=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise MeshError(f"CoACD timed out after {timeout_s:g} s with {kw}") from None
        if proc.returncode != 0 or not dst.is_file():
            raise MeshError(f"CoACD failed (exit code {proc.returncode}) with {kw}")
        with np.load(dst) as out:
            return [out[k] for k in out.files]


def _bisect(piece: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """Cut a piece in two across its longest bounding-box axis (connected halves)."""
    lo, hi = piece.bounds
    ax = int(np.argmax(hi - lo))
    ext = hi - lo + 0.02
    out = []
    for side in (0, 1):
        c = 0.5 * (lo + hi)
        c[ax] += (side - 0.5) * ext[ax] / 2
        e = ext.copy()
        e[ax] /= 2
        half = trimesh.creation.box(extents=e)
        half.apply_translation(c)
        h = trimesh.boolean.intersection([piece, half], engine="manifold")
        out.extend(x for x in h.split(only_watertight=False) if len(x.faces) >= 4)
    return out


def _decompose_piece(piece: trimesh.Trimesh, kw: dict, depth: int = 0) -> list[trimesh.Trimesh]:
    hull = piece.convex_hull
    if piece.is_volume and hull.volume <= 1.02 * piece.volume:
        return [hull]
    # CoACD sometimes aborts or loops on a piece; other seeds usually succeed
    seed = int(kw["seed"])
    for k in [{**kw, "seed": seed + i} for i in range(_SEED_TRIES)]:
        try:
            verts = _coacd_isolated(piece, k)
            return [trimesh.convex.convex_hull(x) for x in verts if len(x) >= 4]
        except MeshError:
            continue
    if depth < 2:
        return [p for h in _bisect(piece) for p in _decompose_piece(h, kw, depth + 1)]
    return [hull]


def _wedges(mesh: trimesh.Trimesh, k: int) -> list[trimesh.Trimesh]:
    """Cut ``mesh`` by ``k`` equal wedges about the z axis; returns the connected pieces."""
    R = 2.0 * float(np.abs(mesh.bounds).max()) + 1.0
    out = []
    for i in range(k):
        a = np.linspace(2 * np.pi * i / k, 2 * np.pi * (i + 1) / k, 6)
        wedge = trimesh.creation.extrude_polygon(
            Polygon(np.vstack([[0.0, 0.0], np.c_[R * np.cos(a), R * np.sin(a)]])), 2 * R
        )
        wedge.apply_translation([0.0, 0.0, -R])
        piece = trimesh.boolean.intersection([mesh, wedge], engine="manifold")
        if len(piece.faces):
            out.extend(c for c in piece.split(only_watertight=False) if len(c.faces) >= 4)
    return out


def _decompose(mesh: trimesh.Trimesh, params: dict) -> list[trimesh.Trimesh]:
    kw = {k: params[k] for k in _COACD_KEYS}
    k = int(params["presplit"])
    if k < 0:
        solidity = mesh.volume / max(mesh.convex_hull.volume, 1e-18)
        k = PRESPLIT_WEDGES if solidity < _SHELL_SOLIDITY else 0
    pieces = _wedges(mesh, k) if k > 1 else [mesh]
    if k > 1 and int(kw["max_convex_hull"]) > 0:
        kw["max_convex_hull"] = max(1, int(kw["max_convex_hull"]) // k)
    parts = [p for piece in pieces for p in _decompose_piece(piece, kw) if p.volume > 1e-12]
    if not parts:
        raise MeshError("convex decomposition returned no parts with positive volume")
    return parts


def convex_parts(
    mesh: trimesh.Trimesh, cache_dir: str | os.PathLike | None = None, **params
) -> list[trimesh.Trimesh]:
    """Convex parts of a watertight ``mesh`` (m), each the convex hull of a CoACD part.

    ``params`` override :data:`DEFAULT_COACD_PARAMS` (unknown names raise ConfigError). Results
    are cached under ``cache_root(cache_dir) / "convex"`` keyed by :func:`cache_key`; a second
    call with the same mesh and parameters loads the same parts from disk.
    """
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError("convex_parts expects a non-empty trimesh.Trimesh")
    p = _params(params)
    path = cache_root(cache_dir) / "convex" / f"{cache_key(mesh, p)}.npz"
    if path.exists():
        try:
            with np.load(path) as data:
                parts = parts_from_npz(data)
            if parts:
                return parts
        except Exception:  # noqa: BLE001 - a corrupt cache entry is rebuilt below
            pass
    parts = _decompose(mesh, p)
    atomic_write_bytes(path, npz_bytes(parts_to_npz(parts)))
    return parts
