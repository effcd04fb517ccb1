#!/usr/bin/env bash
# Re-create the shipped evaluator: GM1 data for train / val / test objects, a lite EM trained on
# it, and its evaluation on the test scenes (the figures of ddg/em/checkpoints/README.md).
#
#   scripts/make_shipped_em.sh [OUT_DIR] [WORKERS]     (default: out/em_data, 2 workers)
#
# Every step resumes: re-running skips the scenes already in a store. On this project's 2-core
# machine the train store (20,100 grasps) took 42 minutes, val and test about 8 and 12, training
# about 10, evaluation about 2.
set -euo pipefail
OUT=${1:-out/em_data}
WORKERS=${2:-2}
DDG=${DDG:-.venv/bin/ddg}
CKPT=ddg/em/checkpoints/em1_lite.safetensors

$DDG generate --out "$OUT/train" --split train --scenes 210 --workers "$WORKERS"
$DDG generate --out "$OUT/val" --split val --scenes 25 --workers "$WORKERS"
$DDG generate --out "$OUT/test" --split test --scenes 50 --workers "$WORKERS"
$DDG train-em --data "$OUT/train" --val-data "$OUT/val" --arch em1 --preset lite \
  --train-where "split = 'train'" --val-where "split = 'val'" --epochs 20 --patience 4 --lr 0.001 \
  --out "$CKPT"
$DDG eval-em --data "$OUT/test" --em "$CKPT" --png docs/em_success_vs_rank.png
