"""Merging many small array groups into one large sharded group (the array half of ``compact``).

A store written by ``ddg generate`` holds one zarr group per scene (~57 files each, so 20k
scenes are over a million files). :func:`merge_groups` copies a batch of groups into one
``arrays/m-<hash>.zarr``: each array of the batch is the members' arrays concatenated along
axis 0, in member order, so a member's rows keep their order and only shift by an offset per
row family (:func:`ddg.data._arrays.array_kind`): grasps (``array_row``, ``grasp_row``), views
(``view_row``), recording frames and contacts (``rec_frame_start`` / ``rec_contact_start``);
``cloud_offsets`` is rebuilt over the concatenated points. A member lacking an optional array
(no EM images, no clouds, no recordings) contributes fill rows that nothing points at.

Chunks along axis 0 stay as small as a per-scene group's (one depth image, 256 trajectories),
so one grasp's read still decodes a few small chunks; the zarr v3 sharding codec packs many
chunks into one file (``_SHARD_ROWS``), which is what cuts the file count. Each array is
written a whole shard at a time (a partial-shard write would read the shard back and rewrite
it), streaming member by member, so memory stays at about one shard per array.

The group is written under a temporary name and renamed into place, so ``m-<hash>.zarr``
exists only complete; its hash names its members, so a re-run of the same batch finds it.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zarr

from ddg.data import _layout as lay
from ddg.data._arrays import CHUNK_ROWS, CODEC, array_kind
from ddg.errors import DatasetError

__all__ = ["Member", "inspect_member", "merge_groups", "merged_name"]

_SHARD_ROWS = {
    "traj": 16384,  # 17 MB of (10, 27) float32 trajectories per file
    "view": 256,  # 26 MB of depth images (77 MB of EM images)
    "points": 1 << 22,  # 50 MB of cloud points
    "frames": 1 << 19,  # 42 MB of (F, 20) joints
    "contacts": 1 << 20,  # 12 MB of (C, 3) positions
}
_OFFSETS = ("traj", "view", "frames", "contacts", "points")


@dataclass
class Member:
    """One array group to merge: its rows per family and its arrays' (trailing shape, dtype)."""

    name: str
    rows: dict[str, int]
    arrays: dict[str, tuple[tuple[int, ...], np.dtype]] = field(default_factory=dict)
    group: zarr.Group | None = None


def merged_name(members: list[str]) -> str:
    return "m-" + hashlib.sha1("\n".join(sorted(members)).encode()).hexdigest()[:16]


def inspect_member(layout: lay.Layout, name: str) -> Member:
    """Open group ``name`` and check that its arrays line up row family by row family. Its
    view rows come from its view arrays (a merged group may hold scenes whose index rows
    already point elsewhere, so the index cannot count them)."""
    path = layout.array_group(name)
    try:
        group = zarr.open_group(store=str(path), mode="r", zarr_format=3)
        arrays = dict(group.arrays())
    except (FileNotFoundError, ValueError, OSError) as exc:
        raise DatasetError(f"array group {path} is missing or unreadable: {exc}") from exc
    if "traj_world" not in arrays:
        raise DatasetError(f"array group {path} has no traj_world; it cannot be merged")
    n_views = next(
        (arrays[a].shape[0] - (a == "cloud_offsets") for a in ("depth", "em", "cloud_offsets")
         if a in arrays), 0
    )  # fmt: skip
    rows = {"traj": arrays["traj_world"].shape[0], "view": n_views, "frames": 0, "contacts": 0}
    rows["points"] = arrays["cloud_points"].shape[0] if "cloud_points" in arrays else 0
    for probe, kind in (("rec_time", "frames"), ("rec_contact_pos", "contacts")):
        if probe in arrays:
            rows[kind] = arrays[probe].shape[0]
    m = Member(name, rows, group=group)
    for a, arr in arrays.items():
        try:
            kind = array_kind(a)
        except DatasetError as exc:
            raise DatasetError(f"array group {path}: {exc}; it cannot be merged") from exc
        want = rows["view"] + 1 if kind == "offsets" else rows[kind]
        if arr.shape[0] != want:
            raise DatasetError(
                f"array group {path}: {a} has {arr.shape[0]} rows, expected {want} "
                f"(its {kind} rows); the group is inconsistent and cannot be merged"
            )
        m.arrays[a] = (tuple(arr.shape[1:]), np.dtype(arr.dtype))
    return m


def offsets_of(members: list[Member]) -> dict[str, dict[str, int]]:
    """member → the first row of its data in the merged group, per row family."""
    out: dict[str, dict[str, int]] = {}
    run = dict.fromkeys(_OFFSETS, 0)
    for m in members:
        out[m.name] = dict(run)
        for k in _OFFSETS:
            run[k] += m.rows[k]
    return out


class _Appender:
    """Writes an array of known length front to back, one whole shard per write."""

    def __init__(self, arr: zarr.Array, shard_rows: int) -> None:
        self.arr, self.shard_rows = arr, shard_rows
        self.parts: list[np.ndarray] = []
        self.n = 0
        self.pos = 0

    def add(self, data: np.ndarray) -> None:
        if len(data):
            self.parts.append(data)
            self.n += len(data)
        if self.n >= self.shard_rows:
            self._flush(self.n // self.shard_rows * self.shard_rows)

    def _flush(self, rows: int) -> None:
        buf = np.concatenate(self.parts) if len(self.parts) > 1 else self.parts[0]
        self.arr[self.pos : self.pos + rows] = buf[:rows]
        self.pos += rows
        rest = buf[rows:]
        self.parts, self.n = ([rest] if len(rest) else []), len(rest)

    def close(self) -> None:
        if self.n:
            self._flush(self.n)
        if self.pos != self.arr.shape[0]:
            raise DatasetError(
                f"merged array {self.arr.name}: wrote {self.pos} of {self.arr.shape[0]} rows"
            )


def _create(group: zarr.Group, name: str, total: int, tail, dtype, kind: str) -> _Appender:
    base = "points" if kind == "offsets" else kind
    inner = max(1, min(CHUNK_ROWS[base], total))
    shard = max(inner, min(_SHARD_ROWS[base], -(-total // inner) * inner))
    shard = shard // inner * inner
    arr = group.create_array(
        name=name,
        shape=(total, *tail),
        chunks=(inner, *tail),
        shards=(shard, *tail),
        dtype=dtype,
        compressors=[CODEC],
        fill_value=0,
    )
    return _Appender(arr, shard)


def merge_groups(layout: lay.Layout, members: list[Member], progress=None) -> str:
    """Write the merged group of ``members`` (in order); returns its name. A complete group of
    that name from an interrupted earlier run is kept (its manifest names the same members)."""
    name = merged_name([m.name for m in members])
    final = layout.array_group(name)
    if final.is_dir():
        have = zarr.open_group(store=str(final), mode="r", zarr_format=3).attrs.get("ddg_merged")
        if have and have.get("members") == [m.name for m in members]:
            return name
        raise DatasetError(f"{final} exists but does not hold the merge of {len(members)} groups")
    tmp = lay.tmp_name(final)
    group = zarr.open_group(store=str(tmp), mode="w", zarr_format=3)
    names: dict[str, tuple] = {}
    for m in members:
        for a, (tail, dtype) in m.arrays.items():
            if a in names and names[a] != (tail, dtype):
                raise DatasetError(
                    f"array {a} of {layout.array_group(m.name)} is {dtype} {tail}, but another "
                    f"group of the batch has {names[a][1]} {names[a][0]}; they cannot be merged"
                )
            names.setdefault(a, (tail, dtype))
    for i, (a, (tail, dtype)) in enumerate(sorted(names.items())):
        kind = array_kind(a)
        if kind == "offsets":
            total = sum(m.rows["view"] for m in members) + 1
        else:
            total = sum(m.rows[kind] for m in members)
        out = _create(group, a, total, tail, dtype, kind)
        p0 = 0
        for m in members:
            if kind == "offsets":
                nv = m.rows["view"]
                if a in m.arrays:
                    off = np.asarray(m.group[a][:], np.int64)
                    out.add((off[:nv] - off[0] + p0).astype(dtype))
                else:
                    out.add(np.full(nv, p0, dtype))
                p0 += m.rows["points"]
            elif a in m.arrays:
                out.add(np.asarray(m.group[a][:]))
            elif m.rows[kind]:
                out.add(np.zeros((m.rows[kind], *tail), dtype))
        if kind == "offsets":
            out.add(np.array([p0], dtype))
        out.close()
        if progress:
            progress(f"{name}: {a} ({i + 1}/{len(names)}, {total:,} rows)")
    group.attrs["ddg_merged"] = {"members": [m.name for m in members]}
    _fsync_tree(tmp)
    os.replace(tmp, final)
    lay._fsync_dir(final.parent)
    return name


def _fsync_tree(path: Path) -> None:
    """fsync every file of a freshly written group before its rename makes it visible."""
    for dirpath, _, files in os.walk(path):
        for f in files:
            fd = os.open(os.path.join(dirpath, f), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        lay._fsync_dir(Path(dirpath))
