#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# One training phase from BASE (default: the shipped weights) on 256x384 crops of both synthetic
# generations in turn (--dataset synthetic-mix), with the photographs of PHOTOS beside the
# bundled ones (fetched from the Debian archive once: `edgestereo photos`, about 75 s and 56 MB).
# Re-running resumes from OUT_DIR/phase<PHASE>_last.pt. THREADS sets torch's threads (default 2).
# Usage: scripts/phase_on_photos.sh PHASE OUT_DIR PHOTOS [TRAIN_ARGS...]: TRAIN_ARGS go last and
# override the rest (a smoke run: --iterations 2).
set -euo pipefail
usage="usage: scripts/phase_on_photos.sh PHASE OUT_DIR PHOTOS [TRAIN_ARGS...]"
phase=${1:?$usage}
out=${2:?$usage}
photos=${3:?$usage}
shift 3
py=${PYTHON:-python3}
base=${BASE:-edgestereo_ros/weights/edgestereo_lite.safetensors}
[ -f "$photos/SOURCES.tsv" ] || $py -m edgestereo_ros.tools.cli photos "$photos"
resume=()
[ -f "$out/phase${phase}_last.pt" ] && resume=(--resume)
$py -m edgestereo_ros.tools.cli train --phase "$phase" --init "$base" --preset lite --out "$out" \
  --threads "${THREADS:-2}" --workers 1 --crop 256 384 --dataset synthetic-mix \
  --photos "$photos" "${resume[@]}" "$@"
echo "trained: $out/phase$phase.safetensors"
