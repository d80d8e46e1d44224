#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The shipped fast weights, edgestereo_lite_fast.safetensors (docs/MODEL.md, "A network in stage
# S's time"): BASE (default: the shipped weights, stage Zi) cut back to stage S's camera-grid
# stages (`edgestereo prune`, OUT_DIR/pruned.safetensors), then one phase-4 run on it, the camera
# refinement alone, synthetic scenes, seed 77 (OUT_DIR/phase4.safetensors; G2 in docs/MODEL.md).
# A rerun skips the prune once done and resumes the run. TRAIN_ARGS go last and override the rest;
# PRUNE_ARGS go to the prune (--no-half-step: "The 1/2 step traded for the step median").
# Usage: scripts/train_fast.sh OUT_DIR PHOTOS [TRAIN_ARGS...]
set -euo pipefail
usage="usage: scripts/train_fast.sh OUT_DIR PHOTOS [TRAIN_ARGS...]"
out=${1:?$usage}
photos=${2:?$usage}
shift 2
py=${PYTHON:-python3}
base=${BASE:-edgestereo_ros/weights/edgestereo_lite.safetensors}
mkdir -p "$out"
[ -f "$out/pruned.safetensors" ] || $py -m edgestereo_ros.tools.cli prune "$base" \
  "$out/pruned.safetensors" ${PRUNE_ARGS:-}
[ -f "$out/phase4.safetensors" ] || BASE="$out/pruned.safetensors" \
  "$(dirname "$0")/phase_on_photos.sh" 4 "$out" "$photos" --dataset synthetic --seed 77 \
  --camera-scales 0.5 0.5 1.0 --iterations 1200 --lr 5e-4 "$@"
echo "trained: $out/phase4.safetensors"
