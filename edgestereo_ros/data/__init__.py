# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Data: synthetic scenes (v1 and v2, with held-out hard splits), their textures and camera
effects, and loaders of real datasets."""

__all__: list[str] = []
