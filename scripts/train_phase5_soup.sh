#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# Stage X of the shipped default, and the range fine-tunes beside it (docs/MODEL.md, "Phase 5
# again, and soups"): from BASE (default: the shipped weights), one phase-5 run with every layer
# per entry DATASET:SEED of RUNS, then the mean of the runs' weights (`edgestereo average`) as
# OUT_DIR/soup.safetensors. The default RUNS from BASE = stage W5 give stage X. Run i writes
# OUT_DIR/run<i>/ through scripts/phase_on_photos.sh, so a finished run is skipped and an
# interrupted one resumes. TRAIN_ARGS go to every run (the range runs: --max-disparity 10 160
# --range-prior log-uniform, with --range-scope v2 for data v2 alone; a camera's unlabeled pairs:
# --real-pair LEFT RIGHT, repeated); one run is its own soup.
# Usage: scripts/train_phase5_soup.sh OUT_DIR PHOTOS [TRAIN_ARGS...]
set -euo pipefail
usage="usage: scripts/train_phase5_soup.sh OUT_DIR PHOTOS [TRAIN_ARGS...]"
out=${1:?$usage}
photos=${2:?$usage}
shift 2
py=${PYTHON:-python3}
runs=()
for run in ${RUNS:-synthetic-mix:78 synthetic:77}; do
  dir="$out/run$((${#runs[@]} + 1))"
  [ -f "$dir/phase5.safetensors" ] || "$(dirname "$0")/phase_on_photos.sh" 5 "$dir" "$photos" \
    --dataset "${run%%:*}" --seed "${run##*:}" --camera-scales 0.5 0.5 1.0 --iterations 1200 \
    --lr 5e-5 "$@"
  runs+=("$dir/phase5.safetensors")
done
if [ ${#runs[@]} -eq 1 ]; then
  cp "${runs[0]}" "$out/soup.safetensors"  # one run is its own soup
else
  $py -m edgestereo_ros.tools.cli average "$out/soup.safetensors" "${runs[@]}"
fi
echo "trained: $out/soup.safetensors (${#runs[@]} runs)"
