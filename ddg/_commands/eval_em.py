"""``ddg eval-em``: an EM's confusion matrix on stored trials, and GM order against EM order."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ddg._commands._output import check_suffix, emit_json


@dataclasses.dataclass
class EvalEm:
    """Score a store's grasps with an EM: TP/FP/TN/FN at 0.5, top grasp GM vs EM, curves."""

    data: Path
    """Store with the grasps to evaluate (scenes the EM never saw)."""
    em: Path | None = None
    """EM checkpoint (.safetensors with its .json sidecar); default: the shipped one."""
    split: str = "test"
    """Split to evaluate (ignored when --where is given)."""
    where: str | None = None
    """SQL filter of the grasps instead of --split."""
    png: Path | None = None
    """Write the success-vs-rank curves (GM, EM, optimal order) here."""
    write_scores: bool = False
    """Store the scores in the index's em1/em2/em3/emg column (the checkpoint's arch)."""
    k: int = 20
    """Ranks in the curves."""
    hand: str = "dlr2"
    """Hand of the grasps."""
    json: bool = False
    """Print the report as JSON."""

    def run(self) -> int:
        from ddg.data import sql_literal
        from ddg.data._scores import write_scores
        from ddg.em import load_checkpoint, make_ranker, shipped_checkpoint
        from ddg.eval import em_evaluation, plot_success_vs_rank

        if self.png:
            check_suffix(self.png, (".png",), "a PNG plot", flag="--png")
        ckpt = self.em or shipped_checkpoint()
        model, config, _ = load_checkpoint(ckpt, hand=self.hand)
        where = self.where or f"split = {sql_literal(self.split)}"
        report = em_evaluation(self.data, make_ranker(model, config), where, self.k,
                               progress=not self.json)  # fmt: skip
        report.summary["checkpoint"] = str(ckpt)
        if self.png:
            report.summary["png"] = str(plot_success_vs_rank(report, self.png))
        if self.write_scores:
            n = write_scores(self.data, config.arch, report.grasp_id, report.score)
            report.summary["scores_written"] = {"column": config.arch, "rows": n}
        if self.json:
            emit_json(report.to_dict())
            return 0
        s = report.summary
        c, t = s["classification"], s["top_grasp"]
        print(f"{ckpt.name} on {s['grasps']} grasps of {s['scenes']} scenes ({where})")
        print(f"  TP {c['tp']}  FP {c['fp']}  TN {c['tn']}  FN {c['fn']}  (threshold 0.5)")
        print(
            f"  accuracy {c['accuracy']:.3f}  balanced {c['balanced_accuracy']:.3f}  "
            f"sensitivity {c['sensitivity']:.3f}  specificity {c['specificity']:.3f}  "
            f"F1 {c['f1']:.3f}  ROC AUC {c['roc_auc']:.3f}  (successes {c['base_rate']:.1%})"
        )
        c2 = s["classification_without_collided"]
        print(f"  without table collisions: accuracy {c2['accuracy']:.3f} on {c2['n']} grasps")
        print(
            f"  top grasp: GM {t['gm_successes']}/{t['scenes']} = {t['gm_rate']:.1%}, "
            f"EM {t['em_successes']}/{t['scenes']} = {t['em_rate']:.1%}, "
            f"optimal {t['optimal_rate']:.1%}; Fisher exact p = {t['fisher_p']:.3g}"
        )
        t = s["top_grasp_path_checked"]
        print(
            f"  top grasp among table-clearing grasps: GM {t['gm_rate']:.1%}, "
            f"EM {t['em_rate']:.1%}, optimal {t['optimal_rate']:.1%}; "
            f"Fisher exact p = {t['fisher_p']:.3g} ({t['scenes']} scenes)"
        )
        if "png" in s:
            print(f"  curves: {s['png']}")
        if "scores_written" in s:
            print(f"  wrote {s['scores_written']['rows']} scores to column {config.arch}")
        return 0
