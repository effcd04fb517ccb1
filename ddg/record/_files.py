"""Output names of recordings a server writes on request: bare ``.rrd`` names, never overwritten.

A name typed into a web page is a file name, not a path: :func:`rrd_file_name` refuses anything
with a folder part, a leading dot or another suffix, so no request can write outside the
server's recording folder. :func:`unused_path` picks ``name.rrd``, else ``name-2.rrd``,
``name-3.rrd`` … and creates it (empty, exclusively) so two requests never get the same file.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

from ddg.errors import ConfigError

__all__ = ["rrd_file_name", "unused_path", "writing_rrd"]

_BAD = re.compile(r"[\x00-\x1f/\\:*?\"<>|]")
_MAX_TRIES = 10_000


def rrd_file_name(text: str) -> str:
    """``text`` stripped, checked to be a bare file name ending in ``.rrd``; ConfigError
    naming the value and the rule otherwise."""
    name = str(text).strip()
    rule = "a bare file name ending in .rrd, e.g. scene-0001.rrd"
    if not name:
        raise ConfigError(f"no file name given; expected {rule}")
    if "/" in name or "\\" in name or name in (".", ".."):
        raise ConfigError(f"file name {text!r} names a folder; expected {rule}")
    if _BAD.search(name):
        raise ConfigError(f"file name {text!r} holds a character out of : * ? \" < > | or a "
                          f"control character; expected {rule}")  # fmt: skip
    if name.startswith("."):
        raise ConfigError(f"file name {text!r} starts with a dot; expected {rule}")
    if not name.endswith(".rrd") or name == ".rrd":
        raise ConfigError(f"file name {text!r} does not end in .rrd; expected {rule}")
    if len(name.encode()) > 200:
        raise ConfigError(f"file name {text!r} is longer than 200 bytes; expected {rule}")
    return name


def unused_path(folder: str | os.PathLike, name: str) -> Path:
    """``folder/name`` if no such file exists, else the first free ``stem-N.rrd`` (N = 2, 3, …);
    the file is created empty (exclusively) before it is returned. ``folder`` is created."""
    name = rrd_file_name(name)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = name[: -len(".rrd")]
    for n in range(1, _MAX_TRIES):
        path = folder / (name if n == 1 else f"{stem}-{n}.rrd")
        try:
            with open(path, "x"):
                return path
        except FileExistsError:
            continue
    raise ConfigError(f"{folder} already holds {_MAX_TRIES} recordings named {stem}-N.rrd")


@contextlib.contextmanager
def writing_rrd(rec, out: Path):
    """Save ``rec`` to a hidden partial file beside ``out`` while the block logs, then move it
    onto ``out`` in one step: an error half-way (a bad --tune method, a missing array) leaves
    ``out`` as it was, never a truncated recording."""
    tmp = out.with_name(f".{out.name}.partial")
    rec.save(tmp)
    try:
        yield
        rec.flush()
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    rec.disconnect()
    os.replace(tmp, out)
