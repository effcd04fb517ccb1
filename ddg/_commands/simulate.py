"""``ddg simulate``: run the paper's grasp trial for every grasp of a file on one scene."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ddg._commands._output import emit_json, emit_table


@dataclasses.dataclass
class Simulate:
    """Run grasp trials (precheck, approach, close, lift 1 m, hold 2 s) and print the outcomes."""

    grasps: Path
    """Grasp file: .npz with `waypoints` (N, W, 7+D) [+ `grasp_type` (N,)], or .json."""
    scene: str | None = None
    """Library scene id OBJECT-SEED, e.g. mug_007-42 (the scene `ddg scene` samples)."""
    mesh: Path | None = None
    """A mesh file of your own instead of a scene: upright, base at z = 0, at the world origin."""
    scale: float = 1.0
    """Scale applied to --mesh (e.g. 0.001 for a file in millimetres)."""
    mass: float = 0.15
    """Mass of a --mesh object, kg."""
    friction: float = 1.0
    """Sliding friction of a --mesh object (MuJoCo units; the paper samples U[0.5, 1])."""
    hand: str = "dlr2"
    """Hand: dlr2 (built in), shadow, or a path to a spec.toml."""
    workers: int = 1
    """Worker processes."""
    json: bool = False
    """Print JSON instead of a table."""

    def run(self) -> int:
        from ddg.errors import ConfigError
        from ddg.sim import ObjectRecipe, simulate_from_file

        if (self.scene is None) == (self.mesh is None):
            raise ConfigError("give exactly one of --scene ID or --mesh PATH")
        if self.scene is not None:
            from ddg.scene import scene_from_id

            target = scene_from_id(self.scene)
        else:
            from ddg.objects import convex_parts, load_user_mesh

            mesh = load_user_mesh(self.mesh, scale=self.scale)
            target = ObjectRecipe.from_parts(
                convex_parts(mesh), mass=self.mass, friction=self.friction, hand=self.hand
            )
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
