#!/usr/bin/env bash
# Re-create the shipped evaluators and their figures (ddg/em/checkpoints/README.md):
# GM1 data for val / train / test objects, EM-G (the default) trained with multi-view pairing,
# and the paper's evaluation on test cases of test objects (ddg eval-gea).
#
#   scripts/make_shipped_em.sh [OUT_DIR] [WORKERS] [TRAIN_SCENES]
#       (defaults: out/em_data, 2 workers, 700 train scenes)
#
# Every step resumes: re-running skips the scenes and test cases already done. On this
# project's 2-core machine generation runs at 7-11 grasps/s (about 10 s a scene), EM-G's
# features and training take about 10 minutes, the evaluation about 20 minutes.
set -euo pipefail
OUT=${1:-out/em_data}
WORKERS=${2:-2}
TRAIN_SCENES=${3:-700}
DDG=${DDG:-.venv/bin/ddg}
CKPT=ddg/em/checkpoints/emg.safetensors

$DDG generate --out "$OUT/val" --split val --scenes 30 --workers "$WORKERS" --no-record
$DDG generate --out "$OUT/train" --split train --scenes "$TRAIN_SCENES" --workers "$WORKERS" \
  --no-record
$DDG train-em --data "$OUT/train" --val-data "$OUT/val" --arch emg --views all --max-views 6 \
  --train-where "split = 'train'" --val-where "split = 'val'" --epochs 30 --patience 5 \
  --out "$CKPT"
$DDG eval-gea --n-cases 300 --full-cases 30 --workers "$WORKERS" \
  --em EMG="$CKPT" --em V3=ddg/em/checkpoints/em1_lite.safetensors --out "$OUT/eval_gea"
