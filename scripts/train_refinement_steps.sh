#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# A further residual step at 1/4 of the camera (training phase 4, 2500 iterations at 5e-4 or
# TRAIN_ARGS' own): the base network's camera refinement grows to 2 steps at 1/4 and 1 at 1/2 (the
# new block starts at zero) and trains with the convex upsampling, the rest frozen, the network
# at the default scale 0.5 in two iterations of three and at full scale in the third. Usage:
# scripts/train_refinement_steps.sh OUT_DIR PHOTOS [TRAIN_ARGS...], as scripts/phase_on_photos.sh
# (which says what they are). Stage U is this from stage T (BASE=T.safetensors, T's file: `git show
# 6a6a406:edgestereo_ros/weights/edgestereo_lite.safetensors`); from the shipped U it trains U on.
set -euo pipefail
exec "$(dirname "$0")/phase_on_photos.sh" 4 \
  "${1:?usage: scripts/train_refinement_steps.sh OUT_DIR PHOTOS}" \
  "${2:?usage: scripts/train_refinement_steps.sh OUT_DIR PHOTOS}" --seed 71 --eval-every 0 \
  --refinement-steps 2 1 --camera-scales 0.5 0.5 1.0 --iterations 2500 --lr 5e-4 "${@:3}"
