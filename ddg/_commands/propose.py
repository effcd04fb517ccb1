"""``ddg propose``: run a generative model on one single view of a scene and save its grasps."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from ddg._commands._output import emit_json, emit_table
from ddg._commands._target import resolve_scene


@dataclasses.dataclass
class Propose:
    """Propose ranked grasps for one view of a scene with GM1 (up to --per-type per grasp type)."""

    out: Path
    """Where to write the proposals (.npz): trajectories, types, likelihoods, ranks, densities."""
    scene: str | None = None
    """Library scene id OBJECT-SEED, e.g. mug_007-42."""
    mesh: Path | None = None
    """A mesh file of your own instead: upright, base at z = 0, at the world origin."""
    scale: float = 1.0
    """Scale applied to --mesh (e.g. 0.001 for a file in millimetres)."""
    mass: float = 0.15
    """Mass of a --mesh object, kg."""
    friction: float = 1.0
    """Friction of a --mesh object (MuJoCo units)."""
    view: int = 0
    """Which of the scene's 20 views to propose from (0: the generating view I0)."""
    gm: Literal["gm1"] = "gm1"
    """Generative model (GM2 is not built yet)."""
    per_type: int = 10
    """Grasps kept per grasp type (paper's GM1 data set: 10)."""
    top: int | None = None
    """Keep only the N best overall."""
    seed: int = 0
    """Seed of the proposal search; the same seed gives the same grasps."""
    hand: str = "dlr2"
    """Hand whose demonstrations the GM was learned from."""
    json: bool = False
    """Print JSON instead of a table."""

    def run(self) -> int:
        from ddg.capture import capture_scene
        from ddg.gm import GRASP_TYPES
        from ddg.gm._pretrained import default_gm1

        scene, obj = resolve_scene(self.scene, self.mesh, self.scale, self.mass, self.friction)
        view = capture_scene(scene, obj).view(self.view)
        gm = default_gm1(self.hand)
        props = gm.propose(view.cloud.points, view.view.position, self.seed, per_type=self.per_type)
        if self.top is not None:
            props = props.top(self.top)
        props.save(self.out)
        order = props.best(len(props))
        rows = [
            {
                "rank": int(props.rank[i]),
                "grasp_type": GRASP_TYPES[int(props.grasp_type[i])],
                "likelihood": float(props.likelihood[i]),
                "wrist_xyz": [round(float(v), 4) for v in props.grasps[i, :3]],
            }
            for i in order
        ]
        if self.json:
            emit_json({"scene": scene.scene_id, "view": view.view_id, "out": str(self.out),
                       "proposals": rows})  # fmt: skip
            return 0
        emit_table(rows)
        print(f"{len(props)} proposals for {scene.scene_id} view {view.view_id}; wrote {self.out}")
        return 0
