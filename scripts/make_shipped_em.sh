#!/usr/bin/env bash
# Re-create the shipped evaluators and their figures (ddg/em/checkpoints/README.md):
# GM1 data for val / train objects, the pre-trained image trunks, EM-G (the default) chosen on
# validation among recipes trained on the same features, EM1 lite on a pre-trained trunk, the
# trunk comparison on validation data, and the paper's evaluation on test cases of test objects
# (ddg eval-gea), and an ensemble of EM-G and EM1 lite chosen on val cases.
#
#   scripts/make_shipped_em.sh [OUT_DIR] [WORKERS] [TRAIN_SCENES]
#       (defaults: out/em_data, 2 workers, 700 train scenes)
#
# The shipped files came from two runs of these steps (ddg/em/checkpoints/README.md): EM-G from
# a 700-scene train store (603 scenes written) made by an earlier GM1, EM1 lite from the first
# 155 scenes of the plan (146 written) made by the current GM1. EM-G's recipe stayed the single
# MLP below because no variant select_emg.py compared did better on validation.
#
# Every step resumes: re-running skips the scenes, views, epochs and test cases already done.
# On this project's 2-core machine generation runs at 4-9 grasps/s (10-25 s a scene, slower
# while other jobs run), EM-G's features and its variants take about 15 minutes, EM1's
# training about 15 minutes, the evaluation about 25 minutes.
set -euo pipefail
OUT=${1:-out/em_data}
WORKERS=${2:-2}
TRAIN_SCENES=${3:-700}
DDG=${DDG:-.venv/bin/ddg}
PY=${PY:-.venv/bin/python}
CK=ddg/em/checkpoints

$DDG generate --out "$OUT/val" --split val --scenes 60 --workers "$WORKERS" --no-record
$DDG generate --out "$OUT/train" --split train --scenes "$TRAIN_SCENES" --workers "$WORKERS" \
  --no-record
scripts/make_trunks.sh "$OUT/pretrain"
$DDG train-em --data "$OUT/train" --val-data "$OUT/val" --arch emg --views all --max-views 6 \
  --epochs 30 --patience 5 --out "$CK/emg.safetensors"
$PY scripts/select_emg.py --train "$OUT/train" --val "$OUT/val" --out "$OUT/select_emg.json"
$DDG train-em --data "$OUT/train" --val-data "$OUT/val" --arch em1 --preset lite --views all \
  --backbone-weights "$CK/trunks/vgg16_lite.safetensors" --lr 0.001 --epochs 20 --patience 4 \
  --out "$CK/em1_lite.safetensors"
$PY scripts/compare_trunks.py --train "$OUT/train" --val "$OUT/val" --arch em1 \
  --train-scenes 100 --views paired all --out "$OUT/trunks_em1.json"
$DDG eval-gea --n-cases 300 --full-cases 30 --workers "$WORKERS" \
  --em EMG="$CK/emg.safetensors" --em V3="$CK/em1_lite.safetensors" --tune GA1 SA1 --tune-em EMG \
  --out "$OUT/eval_gea"
# The ensemble of EM-G and EM1 lite: chosen on val cases (prob or logit mean, or neither), then
# the chosen one on the test cases (ddg/em/checkpoints/README.md, "An ensemble").
ENS="$CK/emg.safetensors+$CK/em1_lite.safetensors"
$DDG eval-gea --split val --n-cases 200 --full-cases 20 --workers "$WORKERS" \
  --em EMG="$CK/emg.safetensors" --em V3="$CK/em1_lite.safetensors" --em ENSP="$ENS" \
  --em ENSL="logit:$ENS" --out "$OUT/eval_gea_val_ens"
$DDG eval-gea --n-cases 300 --full-cases 30 --workers "$WORKERS" \
  --em EMG="$CK/emg.safetensors" --em V3="$CK/em1_lite.safetensors" --em ENSL="logit:$ENS" \
  --out "$OUT/eval_gea_ens"
