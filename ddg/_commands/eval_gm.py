"""``ddg eval-gm``: GM1's grasp success in simulation on novel objects, against a baseline."""

from __future__ import annotations

import dataclasses

import tyro

from ddg._commands._output import emit_json
from ddg.eval import GMQualityConfig


@dataclasses.dataclass
class EvalGm:
    """Simulate GM1's proposals and a random-pose baseline on test scenes; Fisher exact p-values."""

    config: tyro.conf.OmitArgPrefixes[GMQualityConfig] = dataclasses.field(
        default_factory=GMQualityConfig
    )
    json: bool = False
    """Print JSON (summary and per-scene rows) instead of text."""

    def run(self) -> int:
        from ddg.eval import gm_quality

        report = gm_quality(self.config, progress=not self.json)
        if self.json:
            emit_json(report.to_dict())
            return 0
        s = report.summary

        def line(name, r):
            return f"{name:22s} {r['successes']:5d} / {r['trials']:5d} = {100 * r['rate']:5.1f} %"

        print(f"{s['scenes']} scenes of split {self.config.split!r}")
        print(line("GM1 top-ranked grasp", s["gm_top"]))
        print(line("baseline first grasp", s["baseline_top"]))
        print(f"{'':22s} Fisher exact p = {s['top_p_value']:.3g}")
        print(line("GM1 all proposals", s["gm_all"]))
        print(line("baseline all grasps", s["baseline_all"]))
        print(f"{'':22s} Fisher exact p = {s['all_p_value']:.3g}")
        print(f"causes GM1: {s['causes_gm']}")
        print(f"causes baseline: {s['causes_baseline']}")
        return 0
