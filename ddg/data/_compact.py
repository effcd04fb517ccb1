"""Compaction: many small index shards and array groups into few large ones, atomically.

One call does, under ``index/.compact.lock``:

1. **Arrays** (``arrays=True``): per-scene array groups (``s-*``, ``b-*``) and small merged
   ones are copied, in batches of about ``array_scenes`` scenes, into sharded groups
   ``arrays/m-<hash>.zarr`` (``_compact_arrays``). Before the index changes, the batch's
   members are listed in ``index/retired/<m-hash>.json`` with ``retired_at`` null.
2. **Index**: the live index shards are merged into files of about ``target_rows`` grasps
   (the protocol of ``_layout``: grasps file, manifest, scenes file = commit), and every row
   whose arrays were merged has its pointers rewritten (``array_shard``, ``array_row``,
   ``grasp_row``, ``view_row``, ``rec_frame_start``, ``rec_contact_start``) in the same
   file. A scene's scenes row and grasps rows sit in one index shard, so each commit moves
   whole scenes; rows not yet rewritten still point at the old groups, which are intact.
3. **Retire**: once no live row points at a manifest's members it gets ``retired_at``.
4. **Prune** (only with ``prune_older_than=s``): groups retired at least ``s`` seconds ago
   and referenced by no live row are deleted, with their manifest. Nothing else ever deletes
   them (``DatasetWriter.cleanup`` skips retired groups), so a reader that read the index
   before the swap — a ``Dataset`` mid-call, a training job's cached shard list — keeps
   reading until the caller decides it is safe.

**Bounded** (``bounded=True``): steps 1–4 run once per array batch instead of once in all,
so a batch's old groups are retired (and, with ``prune_older_than``, deleted) before the next
batch is written. The extra disk a compaction needs is then one merged batch (about
``array_scenes`` × 3.3 MB) instead of a copy of the whole store — what a store near the paper's
2.4M grasps (~80 GB) needs on one disk — at the cost of one index rewrite per batch.

A crash at any moment leaves a readable store: readers see the old index and old groups, or
the new ones, per index shard. A re-run first completes the merges whose manifests are still
pending (their groups exist, complete, under a deterministic name), then plans new ones;
with nothing small left, a run changes nothing.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ddg.data import _layout as lay
from ddg.data._compact_arrays import inspect_member, merge_groups, offsets_of
from ddg.data._index import IndexQuery
from ddg.data._locate import INDEX_ROW_GROUP
from ddg.errors import ConfigError, DatasetError

__all__ = ["compact"]

# index column → the row family whose offset it takes (``_compact_arrays.offsets_of``)
_GRASP_POINTERS = {
    "array_row": "traj",
    "rec_frame_start": "frames",
    "rec_contact_start": "contacts",
}
_SCENE_POINTERS = {"grasp_row": "traj", "view_row": "view"}


def _rows(path: Path) -> int:
    return pq.ParquetFile(path).metadata.num_rows


def _repoint(table: pa.Table, remap: dict, pointers: dict[str, str]) -> pa.Table:
    """``table`` with the pointers of rows whose ``array_shard`` was merged rewritten."""
    if not remap:
        return table
    old = pa.array(list(remap), pa.string())
    idx = pc.index_in(table["array_shard"], value_set=old)
    if idx.null_count == len(idx):
        return table
    new = pa.array([remap[s][0] for s in remap], pa.string())
    shard = pc.coalesce(pc.take(new, idx), table["array_shard"])
    table = table.set_column(table.schema.get_field_index("array_shard"), "array_shard", shard)
    for col, kind in pointers.items():
        if col not in table.column_names:
            continue
        typ = table.schema.field(col).type
        off = pa.array([remap[s][1][kind] for s in remap], pa.int64())
        add = pc.fill_null(pc.take(off, idx), 0)
        moved = pc.add_checked(table[col].cast(pa.int64()), add)
        if pa.types.is_int32(typ) and pc.max(moved).as_py() is not None:
            if pc.max(moved).as_py() >= 2**31:
                raise DatasetError(
                    f"{col} would pass 2**31 in a merged array group; lower array_scenes"
                )
        i = table.schema.get_field_index(col)
        table = table.set_column(i, col, moved.cast(typ))
    return table


def _merge(layout: lay.Layout, members: list[str], dead: set[str], remap: dict) -> str:
    tag = "\n".join(members) + ("\narrays" if remap else "")
    name = "m-" + hashlib.sha1(tag.encode()).hexdigest()[:16]
    grasps = pa.concat_tables(
        [pq.read_table(layout.grasps_file(s)) for s in members], promote_options="default"
    )
    scenes = pa.concat_tables(
        [pq.read_table(layout.scenes_file(s)) for s in members], promote_options="default"
    )
    grasps = _repoint(grasps, remap, _GRASP_POINTERS)
    scenes = _repoint(scenes, remap, _SCENE_POINTERS)
    # sorted ids give tight row-group statistics, so an id lookup skips all other row groups;
    # small row groups keep a point lookup's decode small (ddg.data._locate)
    grasps = grasps.sort_by("grasp_id")
    scenes = scenes.sort_by("scene_index")
    tmp = lay.tmp_name(layout.grasps_file(name))
    pq.write_table(grasps, tmp, row_group_size=INDEX_ROW_GROUP["grasps"], compression="zstd")
    lay.commit_file(tmp, layout.grasps_file(name))
    # members of merged members are listed too: their files may linger after a crash
    gone = sorted(set(members) | dead)
    lay.atomic_write_bytes(layout.merged_file(name), json.dumps({"members": gone}).encode())
    _before_index_commit(name)
    tmp = lay.tmp_name(layout.scenes_file(name))
    pq.write_table(scenes, tmp, row_group_size=INDEX_ROW_GROUP["scenes"], compression="zstd")
    lay.commit_file(tmp, layout.scenes_file(name))
    for s in members:
        for p in (layout.scenes_file(s), layout.grasps_file(s), layout.merged_file(s)):
            p.unlink(missing_ok=True)
    return name


def _before_index_commit(name: str) -> None:
    """Test hook: runs after a merged index shard's grasps file and manifest are written and
    before its scenes file commits it."""


def _lock(layout: lay.Layout) -> int:
    """Take ``index/.compact.lock``; a lock left by a dead process on this host is taken over."""
    lock = layout.compact_lock
    for _ in (0, 1):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                host, pid = lock.read_text().split(":")
                alive = host != os.uname().nodename or _alive(int(pid))
            except (OSError, ValueError):
                alive = True
            if alive:
                raise DatasetError(
                    f"{lock} exists: another compaction is running (delete it if none is)"
                ) from None
            lock.unlink(missing_ok=True)
            continue
        os.write(fd, f"{os.uname().nodename}:{os.getpid()}".encode())
        return fd
    raise DatasetError(f"cannot take {lock}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _referenced(query: IndexQuery) -> dict[str, tuple[int, int]]:
    """array group → (scenes, views) over the live scenes index."""
    t = query.sql(
        "scenes",
        lambda src: (
            f"SELECT array_shard, count(*), coalesce(sum(n_views), 0) FROM {src} "
            "GROUP BY array_shard ORDER BY array_shard"
        ),
    )
    if t is None:
        return {}
    return {
        s: (int(n), int(v))
        for s, n, v in zip(*(t.column(i).to_pylist() for i in range(3)), strict=True)
    }


def _plan(ref: dict[str, tuple[int, int]], busy: set[str], array_scenes: int) -> list[list[str]]:
    """Batches of groups to merge: every unmerged group and merged ones under half the target,
    small merged ones first (they fill up), each batch ≤ ``array_scenes`` scenes (a lone
    last group joins the batch before) and ≥ 2 groups (one group alone would be a copy)."""
    small = [s for s in ref if s.startswith("m-") and ref[s][0] < array_scenes // 2]
    rest = [s for s in ref if not s.startswith("m-")]
    batches: list[list[str]] = [[]]
    size = 0
    for s in sorted(small) + sorted(rest):
        if s in busy:
            continue
        if batches[-1] and size + ref[s][0] > array_scenes:
            batches.append([])
            size = 0
        batches[-1].append(s)
        size += ref[s][0]
    if len(batches) > 1 and len(batches[-1]) == 1:  # a lone tail joins the batch before
        batches[-2].extend(batches.pop())
    return [b for b in batches if len(b) >= 2]


def _compact_arrays(
    layout: lay.Layout, query: IndexQuery, array_scenes: int, progress, limit: int | None = None
) -> dict:
    """Step 1 of the module docstring for all batches, or the first ``limit`` of them (pending
    ones first); returns the remap {old group: (new, offsets)}."""
    for p in layout.arrays_dir.glob(f"m-*{lay._TMP}*"):  # half-written groups of a dead run
        lay.remove(p)
    ref = _referenced(query)
    retired = layout.retired()
    pending = {m: r for m, r in retired.items() if r["retired_at"] is None}
    batches = [(m, r["members"]) for m, r in pending.items()]
    busy = {s for _, members in batches for s in members} | set(pending)
    batches += [(None, b) for b in _plan(ref, busy, array_scenes)]
    n_batches = len(batches)
    if limit is not None:
        batches = batches[:limit]
    remap: dict[str, tuple[str, dict]] = {}
    for k, (known, names) in enumerate(batches):
        members = [inspect_member(layout, s) for s in names]
        if known is None and progress:
            if limit is None:
                progress(f"array batch {k + 1}/{n_batches}: {len(names)} groups")
            else:
                progress(f"array batch of {len(names)} groups ({n_batches - 1} more after it)")
        name = merge_groups(layout, members, progress)
        if known is None:
            manifest = {"members": names, "retired_at": None}
            lay.atomic_write_bytes(layout.retired_file(name), json.dumps(manifest).encode())
        offs = offsets_of(members)
        remap.update({s: (name, offs[s]) for s in names})
    return remap


def _retire(layout: lay.Layout, query: IndexQuery) -> None:
    live = set(_referenced(query))
    for name, m in layout.retired().items():
        if m["retired_at"] is None and not live & set(m["members"]):
            body = {"members": m["members"], "retired_at": time.time()}
            lay.atomic_write_bytes(layout.retired_file(name), json.dumps(body).encode())


def _prune(layout: lay.Layout, query: IndexQuery, older_than_s: float) -> int:
    live = set(_referenced(query))
    now, n = time.time(), 0
    for name, m in layout.retired().items():
        at = m["retired_at"]
        if at is None or now - at < older_than_s:
            continue
        for s in m["members"]:
            if s not in live and layout.array_group(s).exists():
                lay.remove(layout.array_group(s))
                n += 1
        layout.retired_file(name).unlink(missing_ok=True)
    return n


def _count_files(path: Path) -> int:
    return sum(len(files) for _, _, files in os.walk(path))


def _swap_index(layout: lay.Layout, target_rows: int, remap: dict, progress) -> list[str]:
    """Step 2 of the module docstring; returns the index shards after it."""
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
        moved = remap and any(
            pc.any(pc.is_in(pq.read_table(layout.scenes_file(s), columns=["array_shard"])
                   ["array_shard"], value_set=pa.array(list(remap)))).as_py()
            for s in g
        )  # fmt: skip
        if len(g) < 2 and not moved:
            out.extend(g)
            continue
        dead = layout.superseded(set(g)) & committed
        out.append(_merge(layout, g, dead, remap if moved else {}))
        if progress:
            progress(f"index shard {len(out)}/{len(groups)} committed")
    return out


def compact(
    root: str | os.PathLike,
    target_rows: int = 1_000_000,
    *,
    arrays: bool = True,
    array_scenes: int = 2048,
    prune_older_than: float | None = None,
    bounded: bool = False,
    progress=None,
) -> dict:
    """Merge index shards into files of about ``target_rows`` grasps and (``arrays``) the
    array groups into sharded groups of about ``array_scenes`` scenes; see the module
    docstring for the protocol. Safe beside readers and beside writers that add new shards;
    one compaction at a time (``index/.compact.lock``).

    Args:
        root: the store.
        target_rows: grasps per merged index file.
        arrays: also merge the array groups (False: index only, arrays stay in place).
        array_scenes: scenes per merged array group (2048 × ~3 MB ≈ 6 GB, ~1,000 files).
        prune_older_than: delete array groups retired at least this many seconds ago (0: all
            retired ones); None keeps them.
        bounded: one array batch per index swap, retired (and pruned) before the next is
            written, so the extra disk is one batch, not a copy of the store (module docstring).
        progress: optional ``callable(str)`` for progress lines.

    Returns {"before", "after"} index files, {"arrays_before", "arrays_after"} array groups
    referenced by the index, "files_before" / "files_after" under ``arrays/`` and "pruned".
    """
    if target_rows < 1 or array_scenes < 2:
        raise ConfigError(
            f"target_rows must be >= 1 and array_scenes >= 2; got {target_rows}, {array_scenes}"
        )
    layout = lay.Layout(Path(root))
    lay.read_info(layout.root)
    if not os.access(layout.scenes_dir, os.W_OK):
        raise DatasetError(f"store {layout.root} is read-only (no write permission)")
    fd = _lock(layout)
    query = IndexQuery(layout)
    try:
        files_before = _count_files(layout.arrays_dir)
        arrays_before = len(_referenced(query))
        index_before = len(layout.committed_shards())
        pruned, limit = 0, 1 if bounded else None
        while True:
            remap = _compact_arrays(layout, query, array_scenes, progress, limit) if arrays else {}
            out = _swap_index(layout, target_rows, remap, progress)
            _retire(layout, query)
            if prune_older_than is not None:
                pruned += _prune(layout, query, float(prune_older_than))
            if not (bounded and remap):
                break
        return {
            "before": index_before,
            "after": len(out),
            "arrays_before": arrays_before,
            "arrays_after": len(_referenced(query)),
            "files_before": files_before,
            "files_after": _count_files(layout.arrays_dir),
            "pruned": pruned,
        }
    finally:
        query.close()
        os.close(fd)
        layout.compact_lock.unlink(missing_ok=True)
