"""Direct reads of rows of the store's own zarr v3 arrays, without zarr's async machinery.

A zarr ``Array.__getitem__`` costs about 2 ms of Python per call on this project's machines
(a coroutine per chunk and per shard index, thread hops for each file read), whatever the size;
one grasp's arrays are 13 such calls. The store writes every array the same way (``_arrays._put``
and ``_compact_arrays``): chunked along the first axis only, a regular grid with the default
``/`` chunk keys, little-endian bytes then Blosc, optionally inside a ``sharding_indexed`` codec
whose index (``bytes`` + ``crc32c``) sits at the end of the shard. :class:`RowReader` reads rows of
exactly that layout from the zarr v3 on-disk format (the spec's chunk keys, shard index and
missing-chunk rules: an absent chunk or shard, or an index entry of 2^64 − 1, is fill value) with
one file read per chunk, and the shard indexes cached. An array in any other layout gets
``RowReader.open(...) is None`` and is read through zarr; a test compares both on every array
kind and on missing chunks and shards.

The shard index's crc32c is not checked (zarr checks it); a truncated shard is an error naming
the file.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
from numcodecs import blosc

from ddg.errors import DatasetError

__all__ = ["RowReader"]

_EMPTY = np.uint64(2**64 - 1)
_INDEX_CACHE_SHARDS = 512


def _plain_codecs(codecs: list) -> bool:
    names = [c.get("name") for c in codecs]
    if names != ["bytes", "blosc"]:
        return False
    return codecs[0].get("configuration", {}).get("endian", "little") == "little"


class RowReader:
    """Rows ``start:stop`` of one zarr v3 array on the local disk (layout of the module doc)."""

    def __init__(self, path: Path, meta: dict) -> None:
        self.path = path
        self.shape = tuple(int(v) for v in meta["shape"])
        self.dtype = np.dtype(meta["data_type"]).newbyteorder("<")
        self.fill = np.array(meta.get("fill_value", 0) or 0, dtype=self.dtype)
        grid = tuple(int(v) for v in meta["chunk_grid"]["configuration"]["chunk_shape"])
        codec = meta["codecs"][0]
        if codec["name"] == "sharding_indexed":
            cfg = codec["configuration"]
            self.chunk = tuple(int(v) for v in cfg["chunk_shape"])
            self.per_shard = grid[0] // self.chunk[0]
        else:
            self.chunk, self.per_shard = grid, 0
        self._tail_keys = "/".join("0" for _ in self.shape[1:])
        self._index: dict[int, np.ndarray | None] = {}
        self._lock = threading.Lock()

    @classmethod
    def open(cls, path: Path) -> RowReader | None:
        """A reader for the array at ``path``, or None when it is not in the store's layout."""
        try:
            meta = json.loads((path / "zarr.json").read_text())
        except (OSError, ValueError):
            return None
        if not cls._supported(meta):
            return None
        return cls(path, meta)

    @staticmethod
    def _supported(meta: dict) -> bool:
        try:
            if meta.get("zarr_format") != 3 or meta.get("node_type") != "array":
                return False
            if meta.get("storage_transformers") or meta["chunk_grid"]["name"] != "regular":
                return False
            keys = meta["chunk_key_encoding"]
            if keys["name"] != "default" or keys.get("configuration", {}).get("separator") != "/":
                return False
            shape = meta["shape"]
            grid = meta["chunk_grid"]["configuration"]["chunk_shape"]
            if not shape or list(grid[1:]) != list(shape[1:]):
                return False
            codecs = meta["codecs"]
            if len(codecs) == 1 and codecs[0]["name"] == "sharding_indexed":
                cfg = codecs[0]["configuration"]
                inner = cfg["chunk_shape"]
                index = [c["name"] for c in cfg.get("index_codecs", [])]
                return (
                    _plain_codecs(cfg["codecs"])
                    and list(inner[1:]) == list(shape[1:])
                    and grid[0] % inner[0] == 0
                    and index == ["bytes", "crc32c"]
                    and cfg.get("index_location", "end") == "end"
                )
            return _plain_codecs(codecs)
        except (KeyError, TypeError, IndexError):
            return False

    def _key(self, first: int) -> Path:
        tail = f"/{self._tail_keys}" if self._tail_keys else ""
        return self.path / f"c/{first}{tail}"

    def _shard_index(self, shard: int) -> np.ndarray | None:
        with self._lock:
            if shard in self._index:
                return self._index[shard]
        path = self._key(shard)
        n = self.per_shard * 16 + 4
        try:
            with open(path, "rb") as f:
                f.seek(0, 2)
                size = f.tell()
                if size < n:
                    raise DatasetError(f"shard {path} is truncated ({size} bytes; index {n})")
                f.seek(size - n)
                raw = f.read(n)
            index = np.frombuffer(raw[:-4], dtype="<u8").reshape(self.per_shard, 2)
        except FileNotFoundError:
            index = None
        with self._lock:
            if len(self._index) >= _INDEX_CACHE_SHARDS:
                self._index.clear()
            self._index[shard] = index
        return index

    def _chunk_bytes(self, j: int) -> bytes | None:
        if not self.per_shard:
            try:
                return self._key(j).read_bytes()
            except FileNotFoundError:
                return None
        shard, k = divmod(j, self.per_shard)
        index = self._shard_index(shard)
        if index is None:
            return None
        offset, nbytes = index[k]
        if offset == _EMPTY:
            return None
        with open(self._key(shard), "rb") as f:
            f.seek(int(offset))
            raw = f.read(int(nbytes))
        if len(raw) != int(nbytes):
            raise DatasetError(f"shard {self._key(shard)} is truncated at chunk {k}")
        return raw

    def _chunk(self, j: int) -> np.ndarray:
        raw = self._chunk_bytes(j)
        if raw is None:
            return np.full(self.chunk, self.fill, dtype=self.dtype)
        return np.frombuffer(blosc.decompress(raw), dtype=self.dtype).reshape(self.chunk)

    def rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` (clipped to the array, as numpy slicing) as a new array."""
        start, stop, _ = slice(start, stop).indices(self.shape[0])
        n = max(0, stop - start)
        out = np.empty((n, *self.shape[1:]), dtype=self.dtype.newbyteorder("="))
        c = self.chunk[0]
        pos = start
        while pos < stop:
            j = pos // c
            hi = min(stop, (j + 1) * c)
            out[pos - start : hi - start] = self._chunk(j)[pos - j * c : hi - j * c]
            pos = hi
        return out
