"""``ddg generate``: make a data set the paper's way, resumably, locally or on Ray."""

from __future__ import annotations

import contextlib
import dataclasses
import sys
from pathlib import Path

import tyro

from ddg._commands._output import emit_json
from ddg.data._generate import GenerateConfig


@dataclasses.dataclass
class Generate:
    """Generate scenes → views → GM proposals → MuJoCo trials into a store; re-run to resume."""

    out: Path
    """Store directory (created, or completed when it exists)."""
    config: tyro.conf.OmitArgPrefixes[GenerateConfig] = dataclasses.field(
        default_factory=GenerateConfig
    )
    workers: int = 1
    """Local worker processes (one scene each at a time); at most 2 scenes per worker are in
    flight, so memory stays flat however many are planned."""
    ray: str | None = None
    """Run the scenes as Ray tasks on this cluster: HEAD_IP:6379, "auto" on a cluster node, or
    "local" for a private 2-CPU Ray (docs/cluster.md)."""
    json: bool = False
    """Print the summary as JSON."""

    def run(self) -> int:
        from ddg.data._generate import GenerationInterrupted, generate

        # With --json, stdout is the summary alone: Ray's driver prints cluster events (a node
        # that died) to stdout, so everything said while generating goes to stderr.
        quiet = contextlib.redirect_stdout(sys.stderr) if self.json else contextlib.nullcontext()
        try:
            with quiet:
                summary = generate(self.out, self.config, workers=self.workers,
                                   ray_address=self.ray, progress=not self.json)  # fmt: skip
        except GenerationInterrupted as stop:
            s = stop.summary
            left = s["planned"] - s["already_done"] - s["written"] - s["left_out"]
            print(
                f"ddg: interrupted: {s['written']} scenes written and {s['left_out']} left out "
                f"this run, {left} not done; {self.out} is consistent: re-run the same command "
                "to resume",
                file=sys.stderr,
            )
            return 130
        failed = summary["failed"]
        if self.json:
            emit_json(summary)
        else:
            print(
                f"{self.out}: {summary['written']} scenes written, {summary['left_out']} left "
                f"out (no success), {summary['already_done']} already done; "
                f"{summary['grasps']} grasps in {summary['seconds']:.0f} s"
            )
            print(
                "outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(summary["outcomes"].items()))
            )
        if failed:
            lines = "".join(f"\n  {sid}: {why}" for sid, why in sorted(failed.items()))
            print(
                f"ddg: error: {len(failed)} scenes failed for good (not written):{lines}\n"
                "re-run the same command to retry them",
                file=sys.stderr,
            )
            return 1
        return 0
