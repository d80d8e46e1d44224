#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The shipped default's last stages: cycles of scripts/train_refinement_search.sh, each from the
# weights the previous one wrote, one cycle per seed of SEEDS. The default SEEDS "72 72 73 74 75"
# from BASE = stage U are stages W, W2, W3, W4 and W5. Cycle i writes OUT_DIR/cycle<i>/, and the
# last one's weights are copied to OUT_DIR/phase4.safetensors. A finished cycle is skipped and an
# interrupted one resumes, so running the script again goes on where it stopped. Usage:
# scripts/train_refinement_cycles.sh OUT_DIR PHOTOS [TRAIN_ARGS...], as
# scripts/phase_on_photos.sh; BASE defaults to the shipped weights.
set -euo pipefail
usage="usage: scripts/train_refinement_cycles.sh OUT_DIR PHOTOS [TRAIN_ARGS...]"
out=${1:?$usage}
photos=${2:?$usage}
shift 2
weights=${BASE:-edgestereo_ros/weights/edgestereo_lite.safetensors}
cycle=0
for seed in ${SEEDS:-72 72 73 74 75}; do
  cycle=$((cycle + 1))
  dir="$out/cycle$cycle"
  [ -f "$dir/phase4.safetensors" ] || BASE="$weights" \
    "$(dirname "$0")/train_refinement_search.sh" "$dir" "$photos" --seed "$seed" "$@"
  weights="$dir/phase4.safetensors"
done
cp "$weights" "$out/phase4.safetensors"
echo "trained: $out/phase4.safetensors ($cycle cycles)"
