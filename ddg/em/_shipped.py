"""The EM checkpoint shipped with ddg, and finding checkpoint files on disk."""

from __future__ import annotations

import os
from pathlib import Path

from ddg.errors import DdgError

__all__ = ["CHECKPOINT_SUFFIXES", "SHIPPED_DIR", "find_checkpoints", "shipped_checkpoint"]

SHIPPED_DIR = Path(__file__).parent / "checkpoints"
"""Directory of the shipped checkpoints (each ``.safetensors`` with its ``.json`` sidecar)."""

CHECKPOINT_SUFFIXES = (".safetensors",)
"""Suffixes of EM checkpoint weights files."""


def find_checkpoints(where: str | os.PathLike | None) -> list[Path]:
    """EM checkpoint files at ``where`` (a file, or a directory searched one level deep)."""
    if where is None:
        return []
    where = Path(where)
    if where.is_file():
        return [where]
    if not where.is_dir():
        return []
    return sorted(p for p in where.iterdir() if p.suffix in CHECKPOINT_SUFFIXES and p.is_file())


DEFAULT_STEM = "emg"
"""The shipped default evaluator: EM-G (its figures are in ``checkpoints/README.md``)."""


def shipped_checkpoint() -> Path:
    """The shipped default evaluator (``emg``), else the first shipped checkpoint by name;
    DdgError when none is installed."""
    found = find_checkpoints(SHIPPED_DIR)
    if not found:
        raise DdgError(f"no EM checkpoint shipped in {SHIPPED_DIR}; pass one with --em")
    preferred = [p for p in found if p.stem == DEFAULT_STEM]
    return (preferred or found)[0]
