"""``ddg simulate``: run the paper's grasp trial for every grasp of a file on one scene."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tyro

from ddg._commands._output import emit_json, emit_table
from ddg._commands._target import SceneTarget


@dataclasses.dataclass
class Simulate:
    """Run grasp trials (precheck, approach, close, lift 1 m, hold 2 s) and print the outcomes."""

    grasps: Path
    """Grasp file: .npz with `waypoints` (N, W, 7+D) [+ `grasp_type` (N,)], or .json."""
    target: tyro.conf.OmitArgPrefixes[SceneTarget] = dataclasses.field(default_factory=SceneTarget)
    hand: str = "dlr2"
    """Hand: dlr2 (built in), shadow, or a path to a spec.toml."""
    workers: int = 1
    """Worker processes."""
    json: bool = False
    """Print JSON instead of a table."""

    def run(self) -> int:
        from ddg.sim import ObjectRecipe, simulate_from_file

        scene, obj = self.target.resolve()
        # One recipe for library scenes and user meshes alike, so --hand always applies.
        target = ObjectRecipe.for_object(scene, obj, self.hand)
        results = simulate_from_file(
            target, self.grasps, workers=self.workers, progress=not self.json
        )
        rows = [{"grasp": i, **r.to_dict()} for i, r in enumerate(results)]
        if self.json:
            emit_json(rows)
            return 0
        emit_table(rows, ["grasp", "grasp_type", "outcome", "cause", "sim_time", "wall_time"])
        n_ok = sum(r.success for r in results)
        print(f"{n_ok} of {len(results)} grasps succeeded")
        return 0
