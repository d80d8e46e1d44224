# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The ROS side: the node (plain and managed), its messages, QoS and diagnostics."""

__all__: list[str] = []
