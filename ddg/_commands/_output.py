"""Printing results: a human-readable table by default, JSON with ``--json`` for scripting."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def emit_json(obj) -> None:
    """Write ``obj`` as one JSON document to stdout."""
    json.dump(obj, sys.stdout, default=_jsonable, indent=2)
    sys.stdout.write("\n")


def emit_table(rows: Sequence[dict], columns: Sequence[str] | None = None) -> None:
    """Write rows as an aligned plain-text table to stdout."""
    if not rows:
        print("(no rows)")
        return
    columns = list(columns or rows[0].keys())
    cells = [[_fmt(r.get(c)) for c in columns] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(columns)]
    print("  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)))
    for row in cells:
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)))


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def check_suffix(path, suffixes: Sequence[str], writes: str, flag: str = "--out") -> None:
    """Raise ConfigError unless ``path`` ends in one of ``suffixes`` ('' admits no suffix).

    ``writes`` names the format the command writes, e.g. "a NumPy .npz archive".
    """
    from pathlib import Path

    from ddg.errors import ConfigError

    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        named = " or ".join(s for s in suffixes if s)
        raise ConfigError(
            f"{flag} {path}: this command writes {writes}; name the file with {named}"
            + (f" (not {suffix})" if suffix else "")
        )
