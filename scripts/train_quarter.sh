#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The quarter preset from scratch (docs/MODEL.md, "The quarter network"): the phases of
# edgestereo_ros/training/schedules.py on synthetic-mix scenes with the photographs in PHOTOS
# (fetched there first if missing), 256x384 camera-size crops. On 2 CPU cores a step of phases 2
# and 3 takes about 0.85 s: phase 1 (300 steps) about 7 min, phase 2 (6,000) about 1.4 h, phase 3
# (30,000) about 7 h, so it runs in chunks: with MINUTES set, the run stops after that many
# minutes in all, inside a phase with a checkpoint and OUT_DIR/phase<N>_partial.safetensors, and
# a rerun resumes it. TRAIN_ARGS go to every phase after the rest, so they override it (a smoke
# run: --iterations 2 --crop 128 128).
# Usage: [MINUTES=M] scripts/train_quarter.sh OUT_DIR PHOTOS [TRAIN_ARGS...]
set -euo pipefail
usage="usage: [MINUTES=M] scripts/train_quarter.sh OUT_DIR PHOTOS [TRAIN_ARGS...]"
out=${1:?$usage}
photos=${2:?$usage}
shift 2
py=${PYTHON:-python3}
common=(--preset quarter --out "$out" --threads "${THREADS:-2}" --workers 1 --crop 256 384
  --dataset synthetic-mix --photos "$photos" --seed 0)
deadline=$(($(date +%s) + ${MINUTES:-0} * 60))
[ -f "$photos/SOURCES.tsv" ] || $py -m edgestereo_ros.tools.cli photos "$photos"

# run phase N (then its --init and other flags) unless done; false once the time is spent
run_phase() {
  local n=$1
  shift
  [ -f "$out/phase$n.safetensors" ] && return 0
  local flags=()
  [ -f "$out/phase${n}_last.pt" ] && flags+=(--resume)
  if [ -n "${MINUTES:-}" ]; then
    local left=$(((deadline - $(date +%s)) / 60))
    [ "$left" -ge 1 ] || return 1
    flags+=(--minutes "$left")
  fi
  $py -m edgestereo_ros.tools.cli train --phase "$n" "$@" "${common[@]}" "${flags[@]}" \
    "${train_args[@]}" || exit  # a failed run ends the script with its status
  [ -f "$out/phase$n.safetensors" ]
}

train_args=("$@")
if run_phase 1 && run_phase 2 --init "$out/phase1.safetensors" &&
  run_phase 3 --init "$out/phase2.safetensors"; then
  echo "trained: $out/phase3.safetensors"
else
  echo "stopped after MINUTES=$MINUTES; rerun the same command to resume"
fi
