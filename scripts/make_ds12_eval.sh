#!/usr/bin/env bash
# The paper's V6-V11 at lite scale (docs/gm2.md, "EMs trained on GM1 and GM2 data"): does adding
# GM2 data (DS2) to GM1 data (DS1) make the evaluator better, on both GMs' proposals?
#
#   scripts/make_ds12_eval.sh [OUT_DIR] [WORKERS]      (defaults: out/ds12, 2 workers)
#
# 1. One store with DS1-lite (GM1 proposals, 10 per type, on 117 train scenes: every 6th of
#    the 700-scene plan the shipped EMs were trained on, so every class is in it) and DS2-lite
#    (GM2 proposals, 50 per type, the table-touching grasps left out, on 39 other train scenes:
#    every 18th from the 4th); a val store the same way (30 GM1 and 10 GM2 scenes).
# 2. EM-G trained twice with the shipped recipe on the same store: on DS1 alone
#    (--train-where selects gm = 'GM1'; validated on GM1's val grasps) and on DS1 + DS2
#    (validated on both), with the paper's per-GM sampling (ddg.em.SamplingPolicy).
# 3. ddg eval-gea on the 300 test cases every other run uses: each EM ranks GM1's candidates
#    (DS1, DS12: the paper's V3 and V6 rows, with EM-G for EM1) and GM2's (G2_DS1, G2_DS12:
#    V9-V11), with the paper's test cases.
#
# The generations and the evaluations resume when re-run (the trainings start again). On this
# project's 2-core machine: the stores ~35 min (the two GMs' generations side by side, one
# worker each), the EM-G trainings a minute each, the EM1 trainings ~10 and ~25 min, the EM3
# training ~25 min, each evaluation ~30-40 min: about 3 h 10 min in all.
set -euo pipefail
OUT=${1:-out/ds12}
WORKERS=${2:-2}
DDG=${DDG:-.venv/bin/ddg}
PY=${PY:-.venv/bin/python}
export OMP_NUM_THREADS=1
mkdir -p "$OUT"
ids() {  # ids SPLIT N START STEP: every STEP-th scene of the split's N-scene plan from START
  $PY -c "from ddg.data._generate import plan_scenes as p; print(*p('$1', $2)[$3::$4])"
}
gen() {  # gen GM TRAIN_START TRAIN_STEP VAL_START VAL_STEP
  $DDG generate --out "$OUT/train" --split train --gm "$1" --no-record \
    --scene-ids $(ids train 700 "$2" "$3")
  $DDG generate --out "$OUT/val" --split val --gm "$1" --no-record --scene-ids $(ids val 60 "$4" "$5")
}
gen gm1 0 6 0 2 > "$OUT/gen_gm1.log" 2>&1 &
GM1_PID=$!
sleep 20  # the two writers create the stores one after the other
gen gm2 3 18 1 6 > "$OUT/gen_gm2.log" 2>&1
wait "$GM1_PID"  # fails the script when the GM1 generation failed
train_both() {  # train_both STEM TRAIN-EM-ARGS...: STEM_ds1 on DS1 alone, STEM_ds12 on DS1 + DS2
  local stem=$1
  shift
  $DDG train-em --data "$OUT/train" --val-data "$OUT/val" "$@" \
    --train-where "split = 'train' AND gm = 'GM1'" --val-where "split = 'val' AND gm = 'GM1'" \
    --out "$OUT/${stem}_ds1.safetensors"
  $DDG train-em --data "$OUT/train" --val-data "$OUT/val" "$@" --out "$OUT/${stem}_ds12.safetensors"
}
train_both emg --arch emg --views all --max-views 6 --epochs 30 --patience 5
$DDG eval-gea --n-cases 300 --full-cases 0 --gm2 --paper-cases --workers "$WORKERS" \
  --em DS1="$OUT/emg_ds1.safetensors" --em DS12="$OUT/emg_ds12.safetensors" \
  --gm2-em G2_DS1="$OUT/emg_ds1.safetensors" --gm2-em G2_DS12="$OUT/emg_ds12.safetensors" \
  --out "$OUT/eval"
# 4. The paper's EM1 (lite, on the shipped pre-trained trunk, the shipped EM1 lite's recipe)
#    trained the same two ways, ranking both GMs' candidates; the DS12 EM-Gs again, for pairs.
train_both em1 --arch em1 --preset lite --views all \
  --backbone-weights ddg/em/checkpoints/trunks/vgg16_lite.safetensors --lr 0.001 --epochs 20 \
  --patience 4
$DDG eval-gea --n-cases 300 --full-cases 0 --gm2 --paper-cases --workers "$WORKERS" \
  --em E1_DS1="$OUT/em1_ds1.safetensors" --em E1_DS12="$OUT/em1_ds12.safetensors" \
  --em DS12="$OUT/emg_ds12.safetensors" \
  --gm2-em G2_E1_DS1="$OUT/em1_ds1.safetensors" --gm2-em G2_E1_DS12="$OUT/em1_ds12.safetensors" \
  --gm2-em G2_DS12="$OUT/emg_ds12.safetensors" --out "$OUT/eval_em1"
# 5. The paper's EM3 on DS1 + DS2 (lite: the shipped pre-trained VGG trunk, all 13 conv layers
#    kept frozen so the trunk runs once per view; the paper trains them, hours on this CPU),
#    ranking both GMs' candidates: the V8 and V11 rows. EM1 and EM-G again in the same run, so
#    every row of it shares its trials' physics (the object's support hull since issue #16).
$DDG train-em --data "$OUT/train" --val-data "$OUT/val" --arch em3 --preset lite --views all \
  --backbone-weights ddg/em/checkpoints/trunks/vgg16_lite.safetensors --frozen-image-layers 13 \
  --lr 0.001 --epochs 20 --patience 4 --out "$OUT/em3_ds12.safetensors"
$DDG eval-gea --n-cases 300 --full-cases 0 --gm2 --paper-cases --workers "$WORKERS" \
  --em DS12="$OUT/emg_ds12.safetensors" --em E1_DS12="$OUT/em1_ds12.safetensors" \
  --em E3_DS12="$OUT/em3_ds12.safetensors" \
  --gm2-em G2_DS12="$OUT/emg_ds12.safetensors" --gm2-em G2_E1_DS12="$OUT/em1_ds12.safetensors" \
  --gm2-em G2_E3_DS12="$OUT/em3_ds12.safetensors" --out "$OUT/eval_em3"
