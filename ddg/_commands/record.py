"""``ddg record``: write one store scene (candidates, ranking, trials) to a rerun .rrd."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ddg._commands._output import check_suffix, emit_json


@dataclasses.dataclass
class Record:
    """Write a scene, its ranked GM candidates and their trials to a .rrd with a blueprint."""

    data: Path
    """Store directory (see `ddg stats`)."""
    scene: str
    """Scene id, e.g. mug_021-0 (see `ddg query`)."""
    out: Path
    """Output .rrd file (open it with `rerun FILE.rrd`)."""
    grasps: str = "all"
    """Grasps to record: all, top:N (the N best ranked) or comma-separated grasp ids."""
    em: Path | None = None
    """EM checkpoint (.safetensors) to rank by; default: the stored GM rank."""
    view: int | None = None
    """View whose cloud and depth the layout shows (default: the first kept view)."""
    layout: Path | None = None
    """Blueprint layout file (default: layouts/rerun_scene.toml)."""
    trials: bool = True
    """Also log each grasp's stored trial (--no-trials: candidates and ranking only)."""
    full: int = 10
    """Ranks drawn in full: hand meshes and every trial frame. The others are skeletons and
    their trials' key frames (phase changes, the end), which keeps files small; -1: all."""
    densities: bool = False
    """Also run GM1 on the shown view and log its query densities (world/densities/<type>)."""
    tune: tuple[str, ...] = ()
    """GA/SA methods to tune the EM's top candidate with, e.g. --tune GA1 SA1 (on iteration)."""
    tune_em: Path | None = None
    """EM checkpoint the tuners climb (default: --em, else the shipped evaluator)."""
    why: bool = False
    """Also log why the EM scores its top candidate so: gradient arrows at the wrist
    (world/why/arrows), per-joint bars (why/joints), the occlusion map (why/occlusion)."""
    json: bool = False
    """Print JSON instead of a summary line."""

    def run(self) -> int:
        from ddg.data import Dataset
        from ddg.record import record_scene

        check_suffix(self.out, (".rrd",), "a rerun recording")
        with Dataset.open(self.data) as ds:
            s = record_scene(
                self.out, ds, self.scene, grasps=self.grasps, view_id=self.view, em=self.em,
                layout=self.layout, trials=self.trials, full=None if self.full < 0 else self.full,
                densities=self.densities, tune=self.tune, tune_em=self.tune_em, why=self.why,
            )  # fmt: skip
        if self.json:
            emit_json({k: str(v) if isinstance(v, Path) else v
                       for k, v in dataclasses.asdict(s).items()})  # fmt: skip
            return 0
        print(f"wrote {s.path} ({s.bytes / 1e6:.1f} MB): scene {s.scene_id}, {s.n_candidates} "
              f"candidates ranked by {s.ranker}, {s.n_trials} trials, {s.n_views} views, "
              f"{s.n_tunings} tuning runs, blueprint {s.blueprint}")  # fmt: skip
        return 0
