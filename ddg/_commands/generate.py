"""``ddg generate``: make a data set the paper's way, resumably, locally or on Ray."""

from __future__ import annotations

import dataclasses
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
    """Local worker processes (one scene each at a time)."""
    ray: str | None = None
    """Run the scenes as Ray tasks on this cluster address ("local": a private 2-CPU Ray)."""
    json: bool = False
    """Print the summary as JSON."""

    def run(self) -> int:
        from ddg.data._generate import generate

        summary = generate(self.out, self.config, workers=self.workers, ray_address=self.ray,
                           progress=not self.json)  # fmt: skip
        if self.json:
            emit_json(summary)
            return 0
        print(
            f"{self.out}: {summary['written']} scenes written, {summary['left_out']} left out "
            f"(no success), {summary['already_done']} already done; {summary['grasps']} grasps "
            f"in {summary['seconds']:.0f} s"
        )
        print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(summary["outcomes"].items())))
        return 0
