"""Re-create the bundled demo data set under ``data/demo`` (the viewer's and `make demo`'s default).

Eight scenes of eight classes, test-split objects among them, about 100 GM1 grasps each (up to
10 per grasp type), every trial with its recording, so the viewer has successes, failures and
collisions to show. Each shipped evaluator's scores are stored in its index column (EM-G in
``emg``, EM1 lite in ``em1``), so the viewer's "EM ≠ label" filter and the stored-EM rankers have
them. Deterministic: the same ddg gives the same store. About 10 minutes on 2 cores.

Usage: ``python scripts/make_demo_data.py [--out data/demo] [--workers 2]``
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from ddg.data._generate import GenerateConfig, generate
from ddg.data._scores import write_scores
from ddg.em import load_checkpoint, make_ranker
from ddg.em._shipped import SHIPPED_DIR
from ddg.eval import em_evaluation

SCENES = (
    "mug_021-0",  # test
    "can_017-0",  # test
    "bottle_022-0",  # test
    "bowl_017-0",  # test
    "spoon_014-0",  # test
    "teacup_000-1",
    "shaker_000-2",
    "pan_000-0",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("data/demo"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fresh", action="store_true", help="delete --out first")
    args = ap.parse_args()
    if args.fresh and args.out.exists():
        shutil.rmtree(args.out)
    config = GenerateConfig(split="test", scene_ids=SCENES, per_type=10, cloud_voxel=0.004)
    summary = generate(args.out, config, workers=args.workers)
    print(summary)
    for ckpt in sorted(SHIPPED_DIR.glob("*.safetensors")):  # as `ddg eval-em --write-scores`
        model, em_config, _ = load_checkpoint(ckpt)
        report = em_evaluation(args.out, make_ranker(model, em_config), "true", progress=False)
        n = write_scores(args.out, em_config.arch, report.grasp_id, report.score)
        print(f"{ckpt.name}: {n} scores in column {em_config.arch}")
    size = sum(f.stat().st_size for f in args.out.rglob("*") if f.is_file())
    print(f"{args.out}: {size / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
