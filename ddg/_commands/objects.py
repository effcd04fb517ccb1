"""``ddg objects build`` and ``ddg objects list``."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Annotated, Union

import tyro

from ddg._commands._output import emit_json, emit_table


def default_library_root() -> Path:
    """Where the object library lives: ``$DDG_CACHE/objects`` (default ``~/.cache/ddg/objects``)."""
    return Path(os.environ.get("DDG_CACHE", Path.home() / ".cache" / "ddg")) / "objects"


@dataclasses.dataclass
class ObjectsBuild:
    """Build the 294-object library (meshes, CoACD convex parts); interrupt, re-run to resume."""

    root: Path = dataclasses.field(default_factory=default_library_root)
    """Library directory."""
    ids: tuple[str, ...] = ()
    """Build only these object ids (default: all)."""
    workers: int = 1
    """Worker processes."""

    def run(self) -> int:
        from ddg.objects import ObjectLibrary

        ObjectLibrary(self.root).build(
            ids=list(self.ids) or None, progress=True, workers=self.workers
        )
        return 0


@dataclasses.dataclass
class ObjectsList:
    """List the objects of the library (id, class, split)."""

    cls: Annotated[str | None, tyro.conf.arg(name="class")] = None
    """Only this class."""
    split: str | None = None
    """Only this split: train, val or test."""
    json: bool = False
    """Print JSON instead of a table."""

    def run(self) -> int:
        from ddg.objects import library_specs

        specs = [
            s
            for s in library_specs()
            if (self.cls is None or s.cls == self.cls)
            and (self.split is None or s.split == self.split)
        ]
        _check_filter("class", self.cls, {s.cls for s in library_specs()})
        _check_filter("split", self.split, {s.split for s in library_specs()})
        rows = [
            {"id": s.object_id, "class": s.cls, "split": s.split, "seed": s.seed} for s in specs
        ]
        emit_json(rows) if self.json else emit_table(rows)
        return 0


def _check_filter(name: str, value: str | None, valid: set[str]) -> None:
    from ddg.errors import ConfigError, known

    if value is not None and value not in valid:
        raise ConfigError(f"unknown {name} {value!r}; known: {known(valid)}")


@dataclasses.dataclass
class Objects:
    """The object library: the paper's 20 classes as procedural generators."""

    cmd: Union[  # noqa: UP007 (tyro reads the Annotated members of a typing.Union)
        Annotated[ObjectsBuild, tyro.conf.subcommand("build")],
        Annotated[ObjectsList, tyro.conf.subcommand("list")],
    ]

    def run(self) -> int:
        return self.cmd.run()
