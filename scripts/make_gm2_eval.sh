#!/usr/bin/env bash
# Re-create GM2's figures (docs/gm2_report.md): V1 (GM1), V2 (GM2) and GM1 + the shipped
# ensemble (ENSL) on 100 validation cases of val objects (the check made before the test run),
# then on the 300 test cases of test objects the evaluator's runs use, with the shipped EMs
# ranking GM1's candidates (EMG, V3 = EM1 lite, ENSL) and the ensemble ranking GM2's (V11).
#
#   scripts/make_gm2_eval.sh [OUT_DIR] [WORKERS]      (defaults: out, 2 workers)
#
# Each run resumes when re-run. On this project's 2-core machine a val case takes about 20 s
# per worker (GM1 ~5 s, GM2 ~5 s, the EMs, two or three trials), a test case with every variant
# about 25 s: val ~20 min, test ~60 min with 2 workers.
#
# The third run adds the paper's test cases (--paper-cases: the scenes where one of a GM's
# candidates succeeds, found by simulating them in GM order) to the same variants on the same
# 300 test cases: ~50 min with 2 workers (docs/gm2.md, "The paper's test cases").
set -euo pipefail
OUT=${1:-out}
WORKERS=${2:-2}
DDG=".venv/bin/ddg"
CK="ddg/em/checkpoints"
export OMP_NUM_THREADS=1
ENS="$CK/emg.safetensors+$CK/em1_lite.safetensors"
$DDG eval-gea --split val --n-cases 100 --full-cases 0 --gm2 --workers "$WORKERS" \
  --em ENSL="logit:$ENS" --out "$OUT/gm2_val"
$DDG eval-gea --n-cases 300 --full-cases 0 --gm2 --workers "$WORKERS" \
  --em EMG="$CK/emg.safetensors" --em V3="$CK/em1_lite.safetensors" --em ENSL="logit:$ENS" \
  --gm2-em V11="logit:$ENS" --out "$OUT/gm2_test"
$DDG eval-gea --n-cases 300 --full-cases 0 --gm2 --paper-cases --workers "$WORKERS" \
  --em EMG="$CK/emg.safetensors" --em V3="$CK/em1_lite.safetensors" --em ENSL="logit:$ENS" \
  --gm2-em V11="logit:$ENS" --out "$OUT/gm_paper_cases"
