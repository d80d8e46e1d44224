"""The EdgeStereo network (Song et al., ACCV 2018), standing on torch and numpy alone.

Nothing here imports ROS: the node, the CLI and the tools depend on this subpackage.
"""

from .config import PRESETS, EdgeStereoConfig, preset_config
from .edgestereo import EdgeStereo, StereoOutput
from .flops import count_gflops, count_parameters
from .predictor import StereoPredictor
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
