"""Merging many small index shards into few large ones, atomically (arrays stay in place)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ddg.data import _layout as lay
from ddg.errors import ConfigError, DatasetError

__all__ = ["compact"]


def _rows(path: Path) -> int:
    return pq.ParquetFile(path).metadata.num_rows


def _merge(layout: lay.Layout, members: list[str], dead: set[str]) -> str:
    name = "m-" + hashlib.sha1("\n".join(members).encode()).hexdigest()[:16]
    grasps = pa.concat_tables(
        [pq.read_table(layout.grasps_file(s)) for s in members], promote_options="default"
    )
    scenes = pa.concat_tables(
        [pq.read_table(layout.scenes_file(s)) for s in members], promote_options="default"
    )
    # sorted ids give tight row-group statistics, so an id lookup skips all other row groups
    grasps = grasps.sort_by("grasp_id")
    scenes = scenes.sort_by("scene_index")
    tmp = lay.tmp_name(layout.grasps_file(name))
    pq.write_table(grasps, tmp, row_group_size=65536, compression="zstd")
    lay.commit_file(tmp, layout.grasps_file(name))
    # members of merged members are listed too: their files may linger after a crash
    gone = sorted(set(members) | dead)
    lay.atomic_write_bytes(layout.merged_file(name), json.dumps({"members": gone}).encode())
    tmp = lay.tmp_name(layout.scenes_file(name))
    pq.write_table(scenes, tmp, row_group_size=65536, compression="zstd")
    lay.commit_file(tmp, layout.scenes_file(name))
    for s in members:
        for p in (layout.scenes_file(s), layout.grasps_file(s), layout.merged_file(s)):
            p.unlink(missing_ok=True)
    return name


def compact(root: str | os.PathLike, target_rows: int = 1_000_000) -> dict:
    """Merge the committed index shards into files of about ``target_rows`` grasps each.

    Atomic per merged file: its grasps Parquet, then a manifest naming the shards it replaces,
    then its scenes Parquet (the commit); readers skip replaced shards from that moment, and
    their files are deleted after. Safe beside readers and beside writers that add new
    shards; one compaction at a time (``index/.compact.lock``). Arrays are not moved: rows
    keep pointing at ``arrays/<array_shard>.zarr``. Returns {"before": n, "after": m} files.
    """
    if target_rows < 1:
        raise ConfigError(f"target_rows must be >= 1; got {target_rows}")
    layout = lay.Layout(Path(root))
    lay.read_info(layout.root)
    if not os.access(layout.scenes_dir, os.W_OK):
        raise DatasetError(f"store {layout.root} is read-only (no write permission)")
    lock = layout.root / "index" / ".compact.lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError as exc:
        raise DatasetError(
            f"{lock} exists: another compaction is running (delete it if none is)"
        ) from exc
    try:
        os.write(fd, str(os.getpid()).encode())
        shards = layout.committed_shards()
        committed = set(shards) | layout.superseded(set(shards))
        groups: list[list[str]] = [[]]
        size = 0
        for s in shards:
            n = _rows(layout.grasps_file(s))
            if groups[-1] and size + n > target_rows:
                groups.append([])
                size = 0
            groups[-1].append(s)
            size += n
        out = []
        for g in groups:
            if len(g) < 2:
                out.extend(g)
                continue
            dead = layout.superseded(set(g)) & committed
            out.append(_merge(layout, g, dead))
        return {"before": len(shards), "after": len(out)}
    finally:
        os.close(fd)
        lock.unlink(missing_ok=True)
