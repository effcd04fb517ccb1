#!/usr/bin/env bash
# Re-create the shipped pre-trained image trunks (ddg/em/checkpoints/trunks/README.md): render
# single views of the train objects (and the val objects, for the pretext's validation), then
# pre-train VGG-16 (EM1/EM3) and ResNet-50 (EM2) at the lite preset on class, normals and mask.
#
#   scripts/make_trunks.sh [DATA_DIR] [SCENES_PER_OBJECT] [THREADS]
#       (defaults: out/pretrain/data, 1 scene per object, 1 thread)
#
# Every step resumes: the set skips the scenes already rendered, and each training continues
# after its last finished epoch (checkpoints in DATA_DIR/runs/). On this project's busy 2-core
# machine a view takes about 0.3 s to render (250 scenes, ~5,000 views: about 25 minutes) and
# each training 10-20 minutes. One torch thread: with the cores already busy, two threads ran
# 7x slower per step here (0.54 s against 3.9 s for a batch of 64, VGG-16 lite).
set -euo pipefail
DATA=${1:-out/pretrain/data}
SCENES=${2:-1}
THREADS=${3:-1}
DDG=${DDG:-.venv/bin/ddg}
TRUNKS=ddg/em/checkpoints/trunks

$DDG pretrain-trunk --data "$DATA" --scenes-per-object "$SCENES" --threads "$THREADS" \
  --arch vgg16 --preset lite --epochs 24 --out "$TRUNKS/vgg16_lite.safetensors"
$DDG pretrain-trunk --data "$DATA" --scenes-per-object "$SCENES" --threads "$THREADS" \
  --arch resnet50 --preset lite --epochs 30 --out "$TRUNKS/resnet50_lite.safetensors"
