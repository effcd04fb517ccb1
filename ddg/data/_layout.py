"""Paths, the info.json record and the shard commit protocol of a native store.

A shard is committed when its ``index/scenes/<name>.parquet`` exists under its final name; that
rename is the last step of a write, so a crash at any moment leaves either the whole shard or
files that readers ignore (temporaries, a grasps file without its scenes file, arrays nobody
references). A merged shard (``compact``) lists the shards it replaces in
``index/merged/<name>.json``; once it is committed those members are invisible to readers.

Array compaction copies many array groups into one ``arrays/m-<hash>.zarr`` and names them in
``index/retired/<m-hash>.json`` (``retired_at`` null until the index points at the merged
group, then the time it did). Retired groups are never removed as orphans — a reader that
listed the index before the swap may still read them — only by ``compact(prune_older_than=)``.
While ``index/.compact.lock`` is held no ``m-*`` array entry is an orphan either: one being
written or awaiting its index swap is unreferenced by design.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from ddg.errors import DatasetError

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "Layout",
    "atomic_write_bytes",
    "read_info",
    "tmp_name",
    "write_info",
]

FORMAT = "ddg-store"
FORMAT_VERSION = 1
"""Bumped when a reader of the previous version could no longer read a store."""

_TMP = ".tmp-"


def tmp_name(path: Path) -> Path:
    """A unique temporary sibling of ``path`` (same directory, so a rename is atomic)."""
    return path.with_name(f"{path.name}{_TMP}{os.getpid()}-{secrets.token_hex(4)}")


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit_file(tmp: Path, final: Path) -> None:
    """fsync ``tmp`` and rename it to ``final`` atomically (POSIX rename)."""
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, final)
    _fsync_dir(final.parent)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename (its folder is
    made when missing: git drops the empty ``index/merged/`` of a committed store)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_name(path)
    tmp.write_bytes(data)
    commit_file(tmp, path)


def read_info(root: Path) -> dict:
    """``meta/info.json`` of the store at ``root``, checked for format and version."""
    if not root.is_dir():
        raise DatasetError(f"dataset store {root} does not exist (expected a directory)")
    path = root / "meta" / "info.json"
    if not path.is_file():
        raise DatasetError(f"{root} is not a ddg store: {path} is missing")
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise DatasetError(f"{path} does not describe a {FORMAT!r} store (format field)")
    version = info.get("format_version")
    if not isinstance(version, int):
        raise DatasetError(f"{path} has no integer format_version")
    if version > FORMAT_VERSION:
        raise DatasetError(
            f"{root} has store format version {version}, newer than this ddg reads "
            f"(<= {FORMAT_VERSION}); upgrade ddg"
        )
    return info


def write_info(root: Path, info: dict) -> None:
    """Replace ``meta/info.json`` atomically."""
    atomic_write_bytes(root / "meta" / "info.json", (json.dumps(info, indent=2) + "\n").encode())


@dataclass(frozen=True)
class Layout:
    """The paths of one store; listing methods see committed shards only."""

    root: Path

    @property
    def meta(self) -> Path:
        return self.root / "meta"

    @property
    def scenes_dir(self) -> Path:
        return self.root / "index" / "scenes"

    @property
    def grasps_dir(self) -> Path:
        return self.root / "index" / "grasps"

    @property
    def merged_dir(self) -> Path:
        return self.root / "index" / "merged"

    @property
    def retired_dir(self) -> Path:
        return self.root / "index" / "retired"

    @property
    def compact_lock(self) -> Path:
        return self.root / "index" / ".compact.lock"

    @property
    def arrays_dir(self) -> Path:
        return self.root / "arrays"

    @property
    def objects_dir(self) -> Path:
        return self.root / "objects"

    def make_dirs(self) -> None:
        for d in (self.meta, self.scenes_dir, self.grasps_dir, self.merged_dir, self.arrays_dir):
            d.mkdir(parents=True, exist_ok=True)

    def scenes_file(self, shard: str) -> Path:
        return self.scenes_dir / f"{shard}.parquet"

    def grasps_file(self, shard: str) -> Path:
        return self.grasps_dir / f"{shard}.parquet"

    def merged_file(self, shard: str) -> Path:
        return self.merged_dir / f"{shard}.json"

    def array_group(self, shard: str) -> Path:
        return self.arrays_dir / f"{shard}.zarr"

    def retired_file(self, merged: str) -> Path:
        return self.retired_dir / f"{merged}.json"

    def retired(self) -> dict[str, dict]:
        """merged array group → its manifest {"members": [...], "retired_at": float | None}."""
        out: dict[str, dict] = {}
        try:
            names = sorted(os.listdir(self.retired_dir))
        except FileNotFoundError:
            return out
        for n in names:
            if not n.endswith(".json") or _TMP in n:
                continue
            path = self.retired_dir / n
            try:
                m = json.loads(path.read_text())
                out[n[: -len(".json")]] = {
                    "members": list(m["members"]),
                    "retired_at": m.get("retired_at"),
                }
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise DatasetError(f"retired-arrays manifest {path} is malformed: {exc}") from exc
        return out

    def _stems(self, folder: Path) -> set[str]:
        try:
            names = os.listdir(folder)
        except FileNotFoundError:
            return set()
        return {n[: -len(".parquet")] for n in names if n.endswith(".parquet")}

    def superseded(self, committed: set[str]) -> set[str]:
        """Shards replaced by a committed merged shard (their files may linger after a crash)."""
        out: set[str] = set()
        for name in committed:
            path = self.merged_file(name)
            if name.startswith("m-") and path.is_file():
                try:
                    out.update(json.loads(path.read_text())["members"])
                except (OSError, ValueError, KeyError) as exc:
                    raise DatasetError(f"merged-shard manifest {path} is malformed: {exc}") from exc
        return out

    def committed_shards(self) -> list[str]:
        """Names of the live index shards, sorted: committed and not replaced by a merge."""
        committed = self._stems(self.scenes_dir)
        live = committed - self.superseded(committed)
        # a scenes file without its grasps file cannot come from the commit order; skip it
        grasps = self._stems(self.grasps_dir)
        return sorted(s for s in live if s in grasps)

    def is_committed(self, shard: str) -> bool:
        return self.scenes_file(shard).is_file() and self.grasps_file(shard).is_file()

    def orphans(self, referenced_arrays: set[str], max_age_s: float) -> list[Path]:
        """Leftovers of interrupted writes or merges older than ``max_age_s`` seconds."""
        now = time.time()
        committed = self._stems(self.scenes_dir)
        dead = self.superseded(committed)
        out: list[Path] = []

        def old(p: Path) -> bool:
            try:
                return now - p.stat().st_mtime >= max_age_s
            except FileNotFoundError:
                return False

        for folder in (self.scenes_dir, self.grasps_dir, self.merged_dir, self.meta):
            for p in folder.iterdir() if folder.is_dir() else ():
                stem = p.name.split(".", 1)[0]
                if _TMP in p.name:
                    out.append(p)
                elif folder != self.meta and (
                    stem in dead or (folder != self.scenes_dir and stem not in committed)
                ):
                    out.append(p)
        if self.arrays_dir.is_dir():
            retired = self.retired()
            keep = set(referenced_arrays) | set(retired)
            for m in retired.values():
                keep.update(m["members"])
            compacting = self.compact_lock.exists()
            for p in self.arrays_dir.iterdir():
                stem = p.name.split(".", 1)[0]
                if stem in keep or (compacting and stem.startswith("m-")):
                    continue
                out.append(p)
        return [p for p in out if old(p)]


def remove(path: Path) -> None:
    """Delete a file or directory tree; already gone is fine."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)
