# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""edgestereo_ros: the EdgeStereo network as a ROS 2 stereo node, with its tools.

``edgestereo_ros.model`` stands on torch, numpy and safetensors; the node, the CLI and the tools
build on it.
"""
