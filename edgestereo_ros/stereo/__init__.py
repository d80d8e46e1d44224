# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The ROS-free runtime: one pair through the pipeline, camera geometry, rectification, pairing,
workers and backends; stands on the model, numpy and OpenCV, never on ROS."""

__all__: list[str] = []
