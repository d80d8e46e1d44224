#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# Stage S fine-tuned on synthetic data v2 (edgestereo_ros/data/splits.py) and the original
# scenes in turn, with the camera refinement in the loop (phase 5, learning rate 5e-5). On data
# v2 alone the original held-out scenes got worse. Usage: scripts/finetune_v2.sh OUT_DIR PHOTOS
# [TRAIN_ARGS...], as scripts/phase_on_photos.sh (which says what they are).
set -euo pipefail
exec "$(dirname "$0")/phase_on_photos.sh" 5 "${1:?usage: scripts/finetune_v2.sh OUT_DIR PHOTOS}" \
  "${2:?usage: scripts/finetune_v2.sh OUT_DIR PHOTOS}" --seed 20 --iterations 3000 --lr 5e-5 \
  "${@:3}"
