"""``ddg propose``: run a generative model on one single view of a scene and save its grasps."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tyro

from ddg._commands._output import check_suffix, emit_json, emit_table
from ddg._commands._target import SceneTarget


@dataclasses.dataclass
class Propose:
    """Propose ranked grasps for one view of a scene with GM1 or GM2 (up to --per-type per grasp
    type)."""

    out: Path
    """Where to write the proposals (.npz): trajectories, types, likelihoods, ranks, densities."""
    target: tyro.conf.OmitArgPrefixes[SceneTarget] = dataclasses.field(default_factory=SceneTarget)
    view: int = 0
    """Which of the scene's 20 views to propose from (0: the generating view I0)."""
    gm: str = "gm1"
    """Generative model: gm1, gm2 (view-based, clustered contact models; learned from the
    shipped demonstrations on first use, about half a minute, then cached), or the path of a
    model file `ddg learn-gm` wrote."""
    per_type: int | None = None
    """Grasps kept per grasp type (default: the paper's data sets, GM1 10, GM2 50)."""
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
        from ddg.errors import ConfigError
        from ddg.gm import GRASP_TYPES
        from ddg.gm._learn import GM_KINDS, load_gm
        from ddg.gm._pretrained import default_gm

        check_suffix(self.out, (".npz",), "a NumPy .npz archive")
        scene, obj = self.target.resolve()
        view = capture_scene(scene, obj).view(self.view)
        if self.gm in GM_KINDS:
            gm = default_gm(self.gm, self.hand)
        else:
            from ddg.hands import load_hand

            name = load_hand(self.hand).name  # a spec path: its hand, then known by its name
            gm = load_gm(self.gm)
            if gm.hand.name != name:
                raise ConfigError(f"--gm {self.gm} was learned for hand {gm.hand.name!r}, not "
                                  f"--hand {self.hand!r}")  # fmt: skip
        is_gm2 = type(gm).__name__ == "GM2"
        per_type = (50 if is_gm2 else 10) if self.per_type is None else self.per_type
        props = gm.propose(view.cloud.points, view.view.position, self.seed, per_type=per_type)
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
