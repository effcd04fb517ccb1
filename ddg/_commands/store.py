"""Dataset commands: ``ddg stats``, ``ddg query``, ``ddg compact``, ``ddg import-ddg``,
``ddg export-ddg``."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Annotated

import tyro

from ddg._commands._output import emit_json, emit_table

Positional = tyro.conf.Positional


@dataclasses.dataclass
class Stats:
    """The paper's table "Statistics of the simulated data sets" for a store, per GM and split."""

    root: Positional[Path]
    """The store directory."""
    where: str | None = None
    """Only grasps matching this SQL filter over the grasp columns."""
    json: bool = False
    """Print JSON instead of the table."""

    def run(self) -> int:
        from ddg.data import format_stats, store_stats

        rows = store_stats(self.root, where=self.where)
        emit_json(rows) if self.json else print(format_stats(rows))
        return 0


@dataclasses.dataclass
class Query:
    """Grasps of a store matching a filter, e.g. --where "class = 'mug' AND outcome = 'failure'"."""

    root: Positional[Path]
    """The store directory."""
    where: str | None = None
    """SQL filter over the grasp columns (validated; an unknown column lists the valid ones)."""
    limit: int = 20
    """Rows to print."""
    offset: int = 0
    """Rows to skip (for paging)."""
    json: bool = False
    """Print JSON instead of a table."""

    def run(self) -> int:
        from ddg.data import Dataset, query_grasps

        rows = query_grasps(self.root, self.where, limit=self.limit, offset=self.offset)
        if self.json:
            emit_json(rows)
            return 0
        emit_table(rows)
        with Dataset.open(self.root) as ds:
            total = ds.count(self.where)
        print(f"{len(rows)} of {total} matching grasps (offset {self.offset})")
        return 0


@dataclasses.dataclass
class Compact:
    """Merge a store's many small index files and per-scene array groups into a few large ones.

    Readers keep working throughout; an interrupted run is finished by running it again. The old
    array groups are kept (listed under index/retired/) until --prune-after deletes them."""

    root: Positional[Path]
    """The store directory."""
    target_rows: int = 1_000_000
    """Grasps per merged index file."""
    array_scenes: int = 2048
    """Scenes per merged array group (2048 scenes ≈ 7 GB)."""
    index_only: bool = False
    """Merge the index files only; the array groups stay as they are."""
    prune_after: float | None = None
    """Delete old array groups retired at least this many seconds ago (0: all of them; only when
    no reader that opened the store before this run still reads it). Default: keep them."""
    bounded: bool = False
    """Merge, swap in and (with --prune-after) prune one array batch at a time, so the extra disk
    is one batch of --array-scenes scenes instead of a copy of the store."""
    json: bool = False
    """Print the counts as JSON."""

    def run(self) -> int:
        from ddg.data import compact

        t0 = time.perf_counter()
        out = compact(
            self.root,
            self.target_rows,
            arrays=not self.index_only,
            array_scenes=self.array_scenes,
            prune_older_than=self.prune_after,
            bounded=self.bounded,
            progress=None if self.json else (lambda line: print(f"  {line}", flush=True)),
        )
        if self.json:
            emit_json(out)
            return 0
        print(
            f"compacted {self.root} in {time.perf_counter() - t0:.1f} s: index files "
            f"{out['before']:,} → {out['after']:,}; array groups {out['arrays_before']:,} → "
            f"{out['arrays_after']:,}; files under arrays/ {out['files_before']:,} → "
            f"{out['files_after']:,}; {out['pruned']:,} retired groups pruned"
        )
        return 0


@dataclasses.dataclass
class ImportDdg:
    """Import the original DDG layout (allData/<set>/<object>/<scene>/) into a native store."""

    src: Positional[Path]
    """Folder holding allData/ (or allData itself)."""
    dst: Positional[Path]
    """Native store to create or append to."""
    skip_bad: bool = False
    """Import the good scene folders and list the bad ones instead of stopping at the first."""
    gm: Annotated[str, tyro.conf.arg(help="Generative model tag of the imported grasps.")] = "GM1"
    json: bool = False
    """Print the report as JSON."""

    def run(self) -> int:
        from ddg.data import import_ddg

        report = import_ddg(self.src, self.dst, skip_bad=self.skip_bad, gm=self.gm)
        return _report(report, self.json, "imported")


@dataclasses.dataclass
class ExportDdg:
    """Export a native store to the original DDG layout (data.bin, graspData.data, images/)."""

    src: Positional[Path]
    """Native store."""
    dst: Positional[Path]
    """Folder to write allData/ into."""
    json: bool = False
    """Print the report as JSON."""

    def run(self) -> int:
        from ddg.data import export_ddg

        return _report(export_ddg(self.src, self.dst), self.json, "exported")


def _report(report, as_json: bool, verb: str) -> int:
    if as_json:
        emit_json(report.to_dict())
        return 0
    print(f"{verb} {report.scenes} scenes, {report.grasps} grasps")
    for layout, n in sorted(report.layouts.items()):
        print(f"graspData.data: {layout} in {n} scene{'s' * (n != 1)}")
    for folder, note in report.notes:
        print(f"note {folder}: {note}")
    for folder, why in report.skipped:
        print(f"skipped {folder}: {why}")
    return 0
