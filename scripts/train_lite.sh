#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The lite recipe from scratch: the three phases of edgestereo_ros/training/schedules.py on
# synthetic scenes, then phase 4, the camera refinement alone, and phase 5, every layer with the
# refinement in the loop on 256x384 crops. On 2 CPU cores: phase 1 (100 iterations) about 2 min,
# phase 2 (3000) about 50 min at 1.0 s per iteration, phase 3 (7250) 1.6-2 h at 0.8-1.0 s,
# phase 4 (8000) about 1 h at 0.4 s, phase 5 (1800) about 30 min at 1.0 s: 4-4.5 h in all. At
# full length it has not been run in one go; test/test_train_recipe.py runs it end to end at two
# iterations a phase, resume included. The shipped weights came from a longer lineage
# of warm starts that docs/MODEL.md records step by step. Re-running resumes each phase from its
# last checkpoint. Usage: scripts/train_lite.sh OUT_DIR [TRAIN_ARGS...]: TRAIN_ARGS go to every
# phase after the recipe's own, so they override it (a smoke run: --iterations 2 --crop 128 128).
set -euo pipefail
out=${1:?usage: scripts/train_lite.sh OUT_DIR [TRAIN_ARGS...]}
shift
py=${PYTHON:-python3}
threads=${THREADS:-2}
common=(--preset lite --out "$out" --threads "$threads" --workers 1 --crop 192 384 --seed 0)
resume() { [ -f "$out/phase$1_last.pt" ] && echo --resume || true; }
[ -f "$out/phase1.safetensors" ] || $py -m edgestereo_ros.tools.cli train --phase 1 "${common[@]}" $(resume 1) "$@"
[ -f "$out/phase2.safetensors" ] || $py -m edgestereo_ros.tools.cli train --phase 2 --init "$out/phase1.safetensors" "${common[@]}" $(resume 2) "$@"
[ -f "$out/phase3.safetensors" ] || $py -m edgestereo_ros.tools.cli train --phase 3 --init "$out/phase2.safetensors" "${common[@]}" $(resume 3) "$@"
[ -f "$out/phase4.safetensors" ] || $py -m edgestereo_ros.tools.cli train --phase 4 --init "$out/phase3.safetensors" "${common[@]}" $(resume 4) "$@"
[ -f "$out/phase5.safetensors" ] || $py -m edgestereo_ros.tools.cli train --phase 5 --init "$out/phase4.safetensors" "${common[@]}" --crop 256 384 $(resume 5) "$@"
echo "trained: $out/phase5.safetensors"
