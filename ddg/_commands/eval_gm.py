"""``ddg eval-gm``: GM1's grasp success in simulation on novel objects, against a baseline."""

from __future__ import annotations

import dataclasses

from ddg._commands._output import emit_json


@dataclasses.dataclass
class EvalGm:
    """Simulate GM1's proposals and a random-pose baseline on test scenes; Fisher exact p-values."""

    scenes: int = 50
    """Evaluation scenes (test-split objects, seeds 0, 1, ...)."""
    split: str = "test"
    """Object split to draw the scenes from."""
    per_type: int = 10
    """GM1 grasps kept per grasp type."""
    seed: int = 0
    """Seed of the proposals and the baseline."""
    workers: int = 2
    """Simulation worker processes."""
    json: bool = False
    """Print JSON (summary and per-scene rows) instead of text."""

    def run(self) -> int:
        from ddg.eval import GMQualityConfig, gm_quality

        cfg = GMQualityConfig(n_scenes=self.scenes, split=self.split, per_type=self.per_type,
                              seed=self.seed, workers=self.workers)  # fmt: skip
        report = gm_quality(cfg, progress=not self.json)
        if self.json:
            emit_json(report.to_dict())
            return 0
        s = report.summary

        def line(name, r):
            return f"{name:22s} {r['successes']:5d} / {r['trials']:5d} = {100 * r['rate']:5.1f} %"

        print(f"{s['scenes']} scenes of split {self.split!r}")
        print(line("GM1 top-ranked grasp", s["gm_top"]))
        print(line("baseline first grasp", s["baseline_top"]))
        print(f"{'':22s} Fisher exact p = {s['top_p_value']:.3g}")
        print(line("GM1 all proposals", s["gm_all"]))
        print(line("baseline all grasps", s["baseline_all"]))
        print(f"{'':22s} Fisher exact p = {s['all_p_value']:.3g}")
        print(f"causes GM1: {s['causes_gm']}")
        print(f"causes baseline: {s['causes_baseline']}")
        return 0
