#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The convex upsampling (training phase 7, the recipe's 3000 iterations or --iterations) on the
# frozen base network, which gains one (starting as bilinear) if it has none. Usage:
# scripts/train_upsampling.sh OUT_DIR PHOTOS [TRAIN_ARGS...], as scripts/phase_on_photos.sh (which
# says what they are).
set -euo pipefail
exec "$(dirname "$0")/phase_on_photos.sh" 7 \
  "${1:?usage: scripts/train_upsampling.sh OUT_DIR PHOTOS}" \
  "${2:?usage: scripts/train_upsampling.sh OUT_DIR PHOTOS}" --seed 70 --eval-every 0 "${@:3}"
