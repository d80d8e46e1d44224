#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
# The confidence head (training phase 6, the recipe's 3000 iterations or --iterations) on the
# frozen base network, which gains a head if it has none. Usage: scripts/train_confidence.sh
# OUT_DIR PHOTOS [TRAIN_ARGS...], as scripts/phase_on_photos.sh (which says what they are).
set -euo pipefail
exec "$(dirname "$0")/phase_on_photos.sh" 6 \
  "${1:?usage: scripts/train_confidence.sh OUT_DIR PHOTOS}" \
  "${2:?usage: scripts/train_confidence.sh OUT_DIR PHOTOS}" --seed 60 --eval-every 0 "${@:3}"
