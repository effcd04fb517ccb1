"""The bulk arrays of one shard: a zarr v3 group at ``arrays/<shard>.zarr``.

Grasp-level arrays (row = ``array_row`` of the grasps index):
``traj_world`` / ``traj_cam`` (G, 10, W) float32 waypoints in the world and in the paired view's
OpenCV camera frame (W = 7 + joints; DESIGN.md §2).
View-level arrays (row = the scene's ``view_row`` + position of the view in ``view_ids``):
``depth`` (V, 224, 224) uint16 in the original DDG encoding (``ddg.sensing.ddg_depth_png``:
euclidean distance / 1.4 m · 65535, 0 invalid; decode with ``ddg_depth_from_png``), optional
``em`` (V, 224, 224, 3) float16 EM images, optional ``cloud_points`` (P, 3) float32 world points
with ``cloud_offsets`` (V + 1,) int64.
Recording arrays, ragged (a grasp's slices are named by its ``rec_*`` index columns):
per frame ``rec_time`` (F,), ``rec_phase`` (F,) int8, ``rec_wrist`` (F, 7), ``rec_joints`` (F, D),
``rec_object_pose`` (F, 7), ``rec_contact_count`` (F,) int32; per contact ``rec_contact_pos``
(C, 3), ``rec_contact_normal`` (C, 3), ``rec_contact_force`` (C,), ``rec_contact_link`` (C,) int16.
Chunks are small along the first axis so one grasp's read touches one chunk per array.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import zarr
from zarr.codecs import BloscCodec

from ddg.data._chunks import RowReader
from ddg.errors import DatasetError
from ddg.sim import TrialRecording

__all__ = [
    "CHUNK_ROWS",
    "CODEC",
    "ShardArrays",
    "array_kind",
    "pack_recordings",
    "write_shard_arrays",
]

_CODEC = BloscCodec(cname="zstd", clevel=1, shuffle="shuffle")
_CHUNK_ROWS = {"traj": 256, "view": 1, "points": 65536, "frames": 8192, "contacts": 16384}
CODEC, CHUNK_ROWS = _CODEC, _CHUNK_ROWS

_FRAME_FIELDS = ("time", "phase", "wrist", "joints", "object_pose")
_CONTACT_FIELDS = ("contact_pos", "contact_normal", "contact_force", "contact_link")


def pack_recordings(
    recordings: list[TrialRecording | None], n_joints: int
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Concatenate recordings into the ragged ``rec_*`` arrays.

    Returns (arrays, spans) where spans is (G, 4) int64: frame start, frame count, contact
    start, contact count of each grasp (zeros for a grasp without a recording).
    """
    spans = np.zeros((len(recordings), 4), np.int64)
    parts: dict[str, list[np.ndarray]] = {f: [] for f in _FRAME_FIELDS + _CONTACT_FIELDS}
    counts: list[np.ndarray] = []
    f0 = c0 = 0
    for i, rec in enumerate(recordings):
        if rec is None:
            spans[i] = (f0, 0, c0, 0)
            continue
        nf, nc = rec.n_frames, len(rec.contact_pos)
        spans[i] = (f0, nf, c0, nc)
        for f in _FRAME_FIELDS + _CONTACT_FIELDS:
            parts[f].append(np.asarray(getattr(rec, f)))
        counts.append(np.diff(np.asarray(rec.contact_offsets, np.int64)).astype(np.int32))
        f0, c0 = f0 + nf, c0 + nc
    empty = {
        "time": np.zeros(0, np.float32),
        "phase": np.zeros(0, np.int8),
        "wrist": np.zeros((0, 7), np.float32),
        "joints": np.zeros((0, n_joints), np.float32),
        "object_pose": np.zeros((0, 7), np.float32),
        "contact_pos": np.zeros((0, 3), np.float32),
        "contact_normal": np.zeros((0, 3), np.float32),
        "contact_force": np.zeros(0, np.float32),
        "contact_link": np.zeros(0, np.int16),
    }
    out = {
        f"rec_{f}": (np.concatenate(parts[f]) if parts[f] else empty[f]).astype(empty[f].dtype)
        for f in empty
    }
    out["rec_contact_count"] = np.concatenate(counts) if counts else np.zeros(0, np.int32)
    return out, spans


def array_kind(name: str) -> str:
    """Which axis-0 family an array belongs to: ``traj`` (one row per grasp), ``view`` (per
    kept view), ``offsets`` (``cloud_offsets``, V + 1), ``points``, ``frames`` or ``contacts``
    (ragged recordings); rows of one family line up across a group's arrays."""
    if name.startswith("traj_"):
        return "traj"
    if name in ("depth", "em"):
        return "view"
    if name == "cloud_offsets":
        return "offsets"
    if name == "cloud_points":
        return "points"
    if name.startswith("rec_contact_") and name != "rec_contact_count":
        return "contacts"
    if name.startswith("rec_"):
        return "frames"
    raise DatasetError(
        f"unknown array {name!r}; known: traj_*, depth, em, cloud_points, cloud_offsets, rec_*"
    )


def _put(group: zarr.Group, name: str, data: np.ndarray, kind: str) -> None:
    rows = max(1, min(_CHUNK_ROWS[kind], len(data)))
    arr = group.create_array(
        name=name,
        shape=data.shape,
        chunks=(rows,) + data.shape[1:],
        dtype=data.dtype,
        compressors=[_CODEC],
    )
    if data.size:
        arr[...] = data


def write_shard_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write one shard's arrays (names of the module docstring) into a new zarr group."""
    group = zarr.open_group(store=str(path), mode="w", zarr_format=3)
    for name, data in arrays.items():
        try:
            kind = array_kind(name)
        except DatasetError:
            kind = "points"  # an extra array of an importer: stored, not merged by compact
        _put(group, name, np.ascontiguousarray(data), "points" if kind == "offsets" else kind)


class ShardArrays:
    """Lazy reader of one shard's arrays; each method reads only the slices it returns."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._group: zarr.Group | None = None
        self._arrays: dict[str, zarr.Array] = {}
        self._readers: dict[str, RowReader | zarr.Array | None] = {}

    def _array(self, name: str) -> zarr.Array | None:
        if name not in self._arrays:
            if self._group is None:
                try:
                    self._group = zarr.open_group(store=str(self.path), mode="r", zarr_format=3)
                except (FileNotFoundError, ValueError, OSError) as exc:
                    raise DatasetError(
                        f"array group {self.path} is missing or unreadable: {exc}"
                    ) from exc
            try:
                self._arrays[name] = self._group[name]
            except KeyError:
                return None
        return self._arrays[name]

    def has(self, name: str) -> bool:
        return self._reader(name) is not None

    def _reader(self, name: str) -> RowReader | zarr.Array | None:
        """The direct reader of array ``name`` (:mod:`ddg.data._chunks`), else its zarr array
        (another layout), else None (no such array)."""
        if name not in self._readers:
            self._readers[name] = RowReader.open(self.path / name) or self._array(name)
        return self._readers[name]

    def rows(self, name: str, start: int, stop: int) -> np.ndarray | None:
        """Rows ``start:stop`` of array ``name``, or None when the shard has no such array."""
        arr = self._reader(name)
        if isinstance(arr, RowReader):
            return arr.rows(start, stop)
        return None if arr is None else np.asarray(arr[start:stop])

    def rows_many(self, wanted: list[tuple[str, int, int]]) -> list[np.ndarray | None]:
        """Several ``rows(name, start, stop)``, in order (None for an array the shard lacks).

        One at a time: through :class:`RowReader` a slice is one file read and one decode, so
        there is little to overlap. (The soak's "deque mutated during iteration", once blamed on
        a concurrent read here, was viser's: ``ddg_viz._viser_events``.)"""
        return [self.rows(name, lo, hi) for name, lo, hi in wanted]

    def recordings(self, spans: list[tuple[int, int, int, int]]) -> list[TrialRecording | None]:
        """The recordings of many grasps (one span each, as :meth:`recording`), reading each
        array once over the rows they cover (a scene's trials sit next to each other), not
        once per grasp: ``ddg record`` of a 100-trial scene read 1,300 slices before."""
        spans = [tuple(int(v) for v in sp) for sp in spans]
        live = [sp for sp in spans if sp[1] > 0]
        if not live:
            return [None] * len(spans)
        f_lo, f_hi = min(sp[0] for sp in live), max(sp[0] + sp[1] for sp in live)
        c_lo, c_hi = min(sp[2] for sp in live), max(sp[2] + sp[3] for sp in live)
        got = self.rows_many(
            [(f"rec_{f}", f_lo, f_hi) for f in (*_FRAME_FIELDS, "contact_count")]
            + [(f"rec_{f}", c_lo, c_hi) for f in _CONTACT_FIELDS]
        )
        frames = dict(zip(_FRAME_FIELDS, got[: len(_FRAME_FIELDS)], strict=True))
        counts = got[len(_FRAME_FIELDS)]
        contacts = dict(zip(_CONTACT_FIELDS, got[len(_FRAME_FIELDS) + 1 :], strict=True))
        if any(v is None for v in (*frames.values(), *contacts.values(), counts)):
            raise DatasetError(f"array group {self.path} lacks recording arrays")
        out: list[TrialRecording | None] = []
        for f0, nf, c0, nc in spans:
            if nf == 0:
                out.append(None)
                continue
            a, b = f0 - f_lo, f0 - f_lo + nf
            arrays = {f: v[a:b] for f, v in frames.items()}
            arrays.update({f: v[c0 - c_lo : c0 - c_lo + nc] for f, v in contacts.items()})
            arrays["contact_offsets"] = np.concatenate([[0], np.cumsum(counts[a:b])]).astype(
                np.int32
            )
            out.append(TrialRecording.from_arrays(arrays))
        return out

    def recording(self, spans: tuple[int, int, int, int]) -> TrialRecording | None:
        """The recording of one grasp from its (frame start, frames, contact start, contacts)."""
        return self.recordings([spans])[0]
