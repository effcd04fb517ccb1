"""``ddg eval-gea``: the paper's simulation evaluation (results table, dominance) in one command."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Annotated

import tyro

from ddg._commands._output import emit_json


@dataclasses.dataclass
class EvalGea:
    """GM1 proposes on single views of test objects; V1 (GM1), each --em and each --tune variant
    picks its top grasp; the picks are simulated. Writes report.md, report.json, dominance.png
    and success_vs_rank.png to --out; re-run the same command to resume."""

    out: Path
    """Directory of the run: config.json, cases.jsonl (one line per case) and the report."""
    em: Annotated[list[str], tyro.conf.UseAppendAction] = dataclasses.field(default_factory=list)
    """An EM variant NAME=PATH (repeatable), e.g. V4=ddg/em/checkpoints/em1_lite.safetensors;
    NAME=PATH1+PATH2 ranks by the mean of several EMs' success probabilities, and
    NAME=logit:PATH1+PATH2 by the sigmoid of their mean logit (an ensemble, beyond the paper)."""
    gm2: bool = False
    """Also V2 (the paper's GM2 alone): GM2 proposes on each case's view, 50 per grasp type,
    and its top-ranked grasp is simulated (paired with every other variant)."""
    gm2_em: Annotated[list[str], tyro.conf.UseAppendAction] = dataclasses.field(
        default_factory=list
    )
    """An EM variant NAME=SPEC (as --em, repeatable) that ranks GM2's proposals instead of
    GM1's (the paper's V9-V11); needs --gm2."""
    tune: list[str] = dataclasses.field(default_factory=list)
    """Tuning variants GA1 GA2 GA3 SA1 SA2 SA3 (the paper's V12-V17) of the --tune-em top grasp."""
    tune_em: str | None = None
    """The EM variant the tuning variants start from and climb (default: the first --em)."""
    n_cases: int = 300
    """Test cases (a scene and one kept view each); a re-run with more extends the run."""
    full_cases: int = 20
    """The first K cases simulate every candidate: EM confusion counts and the rank curves."""
    split: str = "test"
    """Object split: test, or val for tuning runs (choices are made on val; report test)."""
    seed: int = 0
    """Seed of the view choice, GM1's search and SA."""
    per_type: int = 10
    """GM1 candidates per grasp type (the paper's 10: about 100 per case)."""
    workers: int = 1
    """Worker processes (cases are independent; this process writes the results)."""
    paper_cases: bool = False
    """Also simulate each variant's candidates in GM order until one succeeds, and report the
    rates on the paper's test cases: the scenes with a successful grasp."""
    hand: str = "dlr2"
    """Hand of GM1 and the EMs."""
    json: bool = False
    """Print report.json instead of the table."""

    def run(self) -> int:
        from ddg.errors import ConfigError, known
        from ddg.eval import (
            GEAConfig,
            gea_evaluation,
            gm_variant,
            on_gm,
            tune_variant,
        )

        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"--out {self.out} is a file; this command writes a directory")
        config = GEAConfig(n_cases=self.n_cases, full_cases=self.full_cases, split=self.split,
                           seed=self.seed, per_type=self.per_type, hand=self.hand,
                           workers=self.workers, paper_cases=self.paper_cases)  # fmt: skip
        variants = [gm_variant()]
        if self.gm2:
            variants.append(gm_variant("V2", "GM2", gm="gm2"))
        for spec in self.em:
            variants.append(self._em_variant(spec, "--em", {v.name for v in variants}))
        if self.gm2_em and not self.gm2:
            raise ConfigError("--gm2-em ranks GM2's proposals: give --gm2 too")
        for spec in self.gm2_em:
            v = self._em_variant(spec, "--gm2-em", {v.name for v in variants})
            variants.append(on_gm(v, v.name, "gm2"))
        ems = {v.name: v for v in variants if v.is_em and v.gm is None}
        if self.tune:
            if not ems:
                raise ConfigError("--tune needs an EM variant to tune against: give --em NAME=PATH")
            base = self.tune_em or next(iter(ems))
            if base not in ems:
                raise ConfigError(f"--tune-em {base}: not an --em variant; known: {known(ems)}")
            for method in self.tune:
                v = tune_variant(method, ems[base])
                if v.name in {x.name for x in variants}:
                    raise ConfigError(f"--tune {method}: variant {v.name} is already taken")
                variants.append(v)
        elif self.tune_em is not None:
            raise ConfigError("--tune-em names the EM of --tune variants; give --tune too")
        report = gea_evaluation(variants, self.out, config, progress=not self.json)
        if self.json:
            emit_json(report.to_dict())
            return 0
        md = Path(report.files["report_md"]).read_text()
        table = [ln for ln in md.splitlines() if ln.startswith("|")]
        s = report.summary
        print(f"{s['n']} cases of split {s['split']!r} ({len(s['skipped'])} scenes skipped, "
              f"{s['full_cases']} fully simulated); {s['run']['trials_this_run']} trials in "
              f"{s['run']['seconds']:.0f} s this run")  # fmt: skip
        n_rows = len(s["variants"]) + 2
        print("\n".join(table[:n_rows]))
        edges = s["dominance"]["edges"]
        print("McNemar p < 0.05: " + (", ".join(f"{a} > {b}" for a, b in edges) or "none"))
        for key in ("report_md", "report_json", "dominance", "success_vs_rank"):
            print(f"  {report.files[key]}")
        return 0

    def _em_variant(self, spec: str, flag: str, taken: set[str]):
        """The EM variant of ``NAME=PATH``, ``NAME=A+B`` or ``NAME=logit:A+B``."""
        from ddg.errors import ConfigError
        from ddg.eval import em_variant, ensemble_variant

        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise ConfigError(f"{flag} {spec!r}: expected NAME=PATH, e.g. V4=em1.safetensors")
        if name in taken:
            raise ConfigError(f"{flag} {spec!r}: variant name {name} is already taken")
        combine, colon, paths = path.partition(":")
        if not colon or combine not in ("prob", "logit"):
            combine, paths = "prob", path
        parts = paths.split("+")
        if len(parts) > 1 and not all(parts):
            raise ConfigError(f"{flag} {spec!r}: expected NAME=PATH1+PATH2 (no empty path)")
        if len(parts) > 1:
            return ensemble_variant(name, [Path(p) for p in parts], self.hand, combine)
        return em_variant(name, Path(path), hand=self.hand)
