# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Training: the phases of Sec. 3.5 and the deviations' 4 and 5, checkpoints, schedules, model
soups, the photo cache, and self-supervised adaptation to a camera (``edgestereo adapt``)."""

__all__: list[str] = []
