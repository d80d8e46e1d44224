#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The best match of a full-range correlation on 1/4 of the camera, seen by the camera
# refinement's 1/4 steps (training phase 4, 2500 iterations at 5e-4 or TRAIN_ARGS' own): the
# base network's 1/4 blocks gain the two input channels (starting at zero) and train with the
# rest of the refinement and the convex upsampling, the network frozen, at the default scale 0.5
# in two iterations of three and at full scale in the third. Usage:
# scripts/train_refinement_search.sh OUT_DIR PHOTOS [TRAIN_ARGS...], as scripts/phase_on_photos.sh
# (which says what they are); the base is the shipped weights unless BASE names another file.
# Stage W is this script from stage U (BASE=U.safetensors); stage W2 the same again from W
# (BASE=W.safetensors: the search is already there, so only the training repeats).
set -euo pipefail
exec "$(dirname "$0")/phase_on_photos.sh" 4 \
  "${1:?usage: scripts/train_refinement_search.sh OUT_DIR PHOTOS}" \
  "${2:?usage: scripts/train_refinement_search.sh OUT_DIR PHOTOS}" --seed 72 --eval-every 0 \
  --refinement-search 48 --camera-scales 0.5 0.5 1.0 --iterations 2500 --lr 5e-4 "${@:3}"
