#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# Stage S fine-tuned on synthetic data v2 (edgestereo_ros/data/splits.py) and the original
# scenes in turn (--dataset synthetic-mix), with the camera refinement in the loop (phase 5 on
# 256x384 crops, learning rate 5e-5). On data v2 alone the original held-out scenes got worse. The photographs come from the Debian archive
# into PHOTOS (fetched once: `edgestereo photos`, about 75 s and 56 MB). Re-running resumes
# from OUT_DIR/phase5_last.pt. Usage: scripts/finetune_v2.sh OUT_DIR PHOTOS [TRAIN_ARGS...]:
# TRAIN_ARGS go after the recipe's own and override it (a smoke run: --iterations 2).
set -euo pipefail
out=${1:?usage: scripts/finetune_v2.sh OUT_DIR PHOTOS [TRAIN_ARGS...]}
photos=${2:?usage: scripts/finetune_v2.sh OUT_DIR PHOTOS [TRAIN_ARGS...]}
shift 2
py=${PYTHON:-python3}
threads=${THREADS:-2}
base=${BASE:-edgestereo_ros/weights/edgestereo_lite.safetensors}
[ -f "$photos/SOURCES.tsv" ] || $py -m edgestereo_ros.tools.cli photos "$photos"
resume=()
[ -f "$out/phase5_last.pt" ] && resume=(--resume)
$py -m edgestereo_ros.tools.cli train --phase 5 --init "$base" --preset lite --out "$out" \
  --threads "$threads" --workers 1 --crop 256 384 --seed 20 --dataset synthetic-mix \
  --photos "$photos" --iterations 3000 --lr 5e-5 "${resume[@]}" "$@"
echo "trained: $out/phase5.safetensors"
