#!/usr/bin/env bash
# The lite recipe from scratch: the three phases of edgestereo_ros/training/schedules.py on
# synthetic scenes (about 2 h on 2 CPU cores, by the seconds per iteration measured in each
# phase; the script itself has not been run end to end in one go). The shipped weights came
# from a longer lineage of warm starts that docs/MODEL.md records step by step. Re-running resumes each phase from its
# last checkpoint. Usage: scripts/train_lite.sh OUT_DIR
set -euo pipefail
out=${1:?usage: scripts/train_lite.sh OUT_DIR}
py=${PYTHON:-python3}
threads=${THREADS:-2}
common=(--preset lite --out "$out" --threads "$threads" --workers 1 --crop 192 384 --seed 0)
resume() { [ -f "$out/phase$1_last.pt" ] && echo --resume || true; }
[ -f "$out/phase1.safetensors" ] || $py -m edgestereo_ros.cli train --phase 1 "${common[@]}" $(resume 1)
[ -f "$out/phase2.safetensors" ] || $py -m edgestereo_ros.cli train --phase 2 --init "$out/phase1.safetensors" "${common[@]}" $(resume 2)
[ -f "$out/phase3.safetensors" ] || $py -m edgestereo_ros.cli train --phase 3 --init "$out/phase2.safetensors" "${common[@]}" $(resume 3)
echo "trained: $out/phase3.safetensors"
