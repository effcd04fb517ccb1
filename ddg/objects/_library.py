"""ObjectLibrary: the 294 objects built to disk (meshes, convex parts, info), resumable.

Layout under ``root``::

    <root>/<object_id>/mesh.ply      the graspable mesh (binary PLY, canonical frame, m)
    <root>/<object_id>/fixture.ply   the stand (stand classes only)
    <root>/<object_id>/parts.npz     convex parts: v<i>/f<i> (object), fixture_v<i>/fixture_f<i>
    <root>/<object_id>/info.json     class, split, seed, volume, extents, n_parts, content hash

Every file is written atomically (temporary file, then :func:`os.replace`) and ``info.json``
last, so an object is complete exactly when its ``info.json`` exists; a re-run skips complete
objects whose content hash and decomposition parameters match and rebuilds the rest.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from ddg.errors import ConfigError, DatasetError
from ddg.objects._classes import check_class
from ddg.objects._convex import (
    DEFAULT_COACD_PARAMS,
    atomic_write_bytes,
    convex_parts,
    npz_bytes,
    parts_from_npz,
    parts_to_npz,
)
from ddg.objects._model import ObjectModel
from ddg.objects._specs import ObjectSpec, make_object, select, spec

FORMAT_VERSION = 1


def _load_mesh(path: Path) -> trimesh.Trimesh:
    return trimesh.load(path, process=False, force="mesh")


def _build_one(root: Path, s: ObjectSpec, cache_dir, params: dict, force: bool) -> tuple[str, bool]:
    """Build one object's files; returns ``(object_id, rebuilt)``."""
    obj = make_object(s)
    folder = root / s.object_id
    info_path = folder / "info.json"
    if not force and info_path.exists():
        try:
            info = json.loads(info_path.read_text())
            files = ["mesh.ply", "parts.npz"] + (["fixture.ply"] if obj.fixture is not None else [])
            if (
                info.get("content_hash") == obj.content_hash
                and info.get("coacd_params") == params
                and all((folder / f).is_file() for f in files)
            ):
                return s.object_id, False
        except (OSError, ValueError):
            pass
    parts = convex_parts(obj.mesh, cache_dir=cache_dir, **params)
    atomic_write_bytes(folder / "mesh.ply", obj.mesh.export(file_type="ply"))
    if obj.fixture is not None:
        atomic_write_bytes(folder / "fixture.ply", obj.fixture.export(file_type="ply"))
    arrays = {**parts_to_npz(parts), **parts_to_npz(list(obj.fixture_parts), prefix="fixture_")}
    atomic_write_bytes(folder / "parts.npz", npz_bytes(arrays))
    info = {
        "format_version": FORMAT_VERSION,
        "object_id": s.object_id,
        "class": s.cls,
        "split": s.split,
        "seed": s.seed,
        "index": s.index,
        "volume_m3": obj.volume,
        "extents_m": [float(x) for x in obj.extents],
        "n_faces": len(obj.mesh.faces),
        "n_parts": len(parts),
        "parts_volume_m3": float(sum(p.volume for p in parts)),
        "has_fixture": obj.fixture is not None,
        "n_fixture_parts": len(obj.fixture_parts),
        "content_hash": obj.content_hash,
        "coacd_params": params,
    }
    atomic_write_bytes(info_path, json.dumps(info, indent=1).encode())
    return s.object_id, True


class ObjectLibrary:
    """The 294-object library on disk under ``root`` (see the module docstring for the layout).

    ``coacd_params`` override :data:`~ddg.objects.DEFAULT_COACD_PARAMS`; ``cache_dir`` is the
    convex-part cache (default ``$DDG_CACHE`` or ``~/.cache/ddg``).
    """

    def __init__(self, root: str | os.PathLike, cache_dir=None, **coacd_params) -> None:
        self.root = Path(root)
        self.cache_dir = cache_dir
        self.params = {**DEFAULT_COACD_PARAMS, **coacd_params}

    def list(self, cls: str | None = None, split: str | None = None) -> list[ObjectSpec]:
        """Library specs, optionally filtered by class and split ("train", "val", "test")."""
        return select(cls, split)

    def build(
        self, ids=None, progress: bool = True, workers: int = 1, force: bool = False
    ) -> list[str]:
        """Build (or resume building) the objects ``ids`` (default: all 294).

        Skips complete objects whose content hash matches; Ctrl-C leaves only complete objects
        or none, so re-running resumes. ``workers`` > 1 builds in that many processes. Returns
        the ids that were (re)built.
        """
        specs = [spec(i) for i in ids] if ids is not None else select()
        if workers < 1:
            raise ConfigError(f"workers must be >= 1, got {workers}")
        self.root.mkdir(parents=True, exist_ok=True)
        built: list[str] = []
        bar = tqdm(total=len(specs), desc="objects", unit="obj", disable=not progress)
        try:
            if workers == 1:
                for s in specs:
                    oid, rebuilt = _build_one(self.root, s, self.cache_dir, self.params, force)
                    built += [oid] if rebuilt else []
                    bar.update()
            else:
                with ProcessPoolExecutor(workers) as ex:
                    futs = [
                        ex.submit(_build_one, self.root, s, self.cache_dir, self.params, force)
                        for s in specs
                    ]
                    try:
                        for fut in as_completed(futs):
                            oid, rebuilt = fut.result()
                            built += [oid] if rebuilt else []
                            bar.update()
                    except BaseException:
                        ex.shutdown(wait=False, cancel_futures=True)
                        raise
        finally:
            bar.close()
        return sorted(built)

    def is_built(self, object_id: str) -> bool:
        """Whether ``object_id`` has a complete folder (its ``info.json`` exists)."""
        spec(object_id)
        return (self.root / object_id / "info.json").is_file()

    def info(self, object_id: str) -> dict:
        """The object's ``info.json``; DatasetError if it is not built."""
        if not self.is_built(object_id):
            raise DatasetError(f"object {object_id!r} is not built under {self.root}; run build()")
        return json.loads((self.root / object_id / "info.json").read_text())

    def get(self, object_id: str) -> ObjectModel:
        """The object, read from disk when built, else generated (parts: :meth:`parts`)."""
        s = spec(object_id)
        if not self.is_built(object_id):
            return make_object(s)
        folder = self.root / object_id
        mesh = _load_mesh(folder / "mesh.ply")
        fixture, fparts = None, ()
        if (folder / "fixture.ply").is_file():
            fixture = _load_mesh(folder / "fixture.ply")
            with np.load(folder / "parts.npz") as data:
                fparts = tuple(parts_from_npz(data, prefix="fixture_"))
        return ObjectModel(s.object_id, s.cls, s.split, mesh, fixture, fparts, s.seed)

    def parts(self, object_id: str) -> list[trimesh.Trimesh]:
        """The object's convex parts (builds the object first when it is not built)."""
        if not self.is_built(object_id):
            self.build([object_id], progress=False)
        with np.load(self.root / object_id / "parts.npz") as data:
            return parts_from_npz(data)

    def classes(self) -> list[str]:
        """Classes present in the library, in :data:`~ddg.objects.CLASSES` order."""
        seen = []
        for s in select():
            if check_class(s.cls) not in seen:
                seen.append(s.cls)
        return seen
