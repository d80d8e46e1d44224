# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The EdgeStereo network (Song et al., ACCV 2018) on torch and numpy (safetensors for files).

Nothing here imports ROS: the node, the CLI and the tools depend on this subpackage.
"""

from .config import PRESETS, EdgeStereoConfig, preset_config
from .edgestereo import EdgeStereo, StereoOutput
from .flops import count_gflops, count_parameters
from .predictor import PREDICTOR_BACKENDS, StereoPredictor
from .traced import TracedEdgeStereo
from .weights import WeightsError, load_weights, save_weights

__all__ = [
    "EdgeStereo",
    "EdgeStereoConfig",
    "StereoOutput",
    "PRESETS",
    "preset_config",
    "build_model",
    "count_gflops",
    "count_parameters",
    "StereoPredictor",
    "PREDICTOR_BACKENDS",
    "TracedEdgeStereo",
    "WeightsError",
    "load_weights",
    "save_weights",
]


def build_model(
    preset: str = "lite", edge: bool = True, context_pyramid: str = "P-2_4_8_16", **overrides
) -> EdgeStereo:
    """EdgeStereo (``edge=True``) or CP-RPN (``edge=False``) for a named preset."""
    return EdgeStereo(
        preset_config(preset, edge=edge, context_pyramid=context_pyramid, **overrides)
    )
