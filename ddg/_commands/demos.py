"""``ddg demo-record`` and ``ddg learn-gm``: teach the system a grasp of one's own."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

import tyro

from ddg._commands._output import check_suffix, emit_json
from ddg._commands._target import SceneTarget


@dataclasses.dataclass
class DemoRecord:
    """Save a demonstration: run the trial of a waypoint file on a scene and, if it succeeds,
    write the demonstration (the object's cloud from 6 views, the approach, the closing)."""

    waypoints: Path
    """Waypoint file: .npz with `waypoints` (W, 7+D) or (1, W, 7+D), or .json (as `ddg
    simulate --grasps`); world frame, the last waypoint is the grasp."""
    grasp_type: str
    """Grasp type of the demonstration, e.g. power (one of ddg.gm.GRASP_TYPES)."""
    out: Path
    """Demonstration file to write (.npz; `ddg learn-gm --demos` reads a folder of them)."""
    target: tyro.conf.OmitArgPrefixes[SceneTarget] = dataclasses.field(default_factory=SceneTarget)
    hand: str = "dlr2"
    """Hand: dlr2 (built in), shadow, or a path to a spec.toml."""
    name: str | None = None
    """Name of the demonstration (default GRASP_TYPE:OBJECT)."""
    json: bool = False
    """Print JSON instead of a line."""

    def run(self) -> int:
        from ddg.gm.demos._record import record_demonstration
        from ddg.hands import load_hand
        from ddg.sim._many import load_grasps

        check_suffix(self.out, (".npz",), "a demonstration .npz")
        scene, obj = self.target.resolve()
        w, _ = load_grasps(self.waypoints, 7 + load_hand(self.hand).n_joints)
        if len(w) != 1:
            from ddg.errors import ConfigError

            raise ConfigError(f"{self.waypoints} holds {len(w)} grasps; a demonstration is one")
        demo, result = record_demonstration(scene, obj, w[0], self.grasp_type, self.hand,
                                            name=self.name)  # fmt: skip
        self.out.parent.mkdir(parents=True, exist_ok=True)
        demo.save(self.out)
        facts = {"out": str(self.out), "name": demo.name, "hand": demo.hand,
                 "scene": scene.scene_id, "outcome": result.outcome,
                 "cloud_points": int(len(demo.cloud))}  # fmt: skip
        if self.json:
            emit_json(facts)
        else:
            print(f"trial {result.outcome}: wrote demonstration {demo.name} ({len(demo.cloud)} "
                  f"cloud points, hand {demo.hand}) to {self.out}")  # fmt: skip
        return 0


@dataclasses.dataclass
class LearnGm:
    """Learn a generative model (GM1 or GM2) from a folder of demonstrations; `ddg propose --gm
    FILE` then proposes with it."""

    demos: Path
    """Folder of demonstration files (*.npz), all of one hand."""
    out: Path
    """Generative model file to write (.npz)."""
    gm: Literal["gm1", "gm2"] = "gm1"
    """Which model: gm1 (a grasp model per demonstration) or gm2 (view models, clustered
    contact models)."""
    hand: str | None = None
    """Check that the demonstrations are for this hand (default: whichever hand they are for)."""
    json: bool = False
    """Print JSON instead of a line."""

    def run(self) -> int:
        from ddg.gm._learn import learn_gm, load_demo_dir

        check_suffix(self.out, (".npz",), "a generative model .npz")
        from ddg.hands import load_hand

        hand = load_hand(self.hand).name if self.hand else None  # a spec path: by its name after
        demos = load_demo_dir(self.demos, hand)
        gm = learn_gm(demos, self.gm)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        gm.save(self.out)
        facts = {"out": str(self.out), "gm": self.gm, "hand": demos[0].hand,
                 "demonstrations": [d.name for d in demos]}  # fmt: skip
        if self.json:
            emit_json(facts)
        else:
            print(f"learned {self.gm.upper()} from {len(demos)} demonstrations (hand "
                  f"{demos[0].hand}); wrote {self.out}")  # fmt: skip
        return 0
