# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""A pair's results as the messages the node publishes and ``edgestereo bag`` writes.

``pair_outputs`` is the one pair pipeline: ``pipeline.run_pair`` for the arrays, then
``disparity``, ``disparity_image``, ``edge``, ``confidence``, ``depth`` and ``points2``, the
disparity and the cloud as stereo_image_proc lays them out.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from ..model import StereoPredictor
from ..stereo.camera import search_range, stereo_geometry
from ..stereo.invalidation import mark_invalid
from ..stereo.pipeline import OutputSelection, PairResult, run_pair
from ..stereo.reprojection import stereo_camera
from .conversions import float_image, output_messages
from .pointcloud import point_cloud_message

__all__ = ["CloudLayout", "PairOutputs", "pair_outputs"]


@dataclass(frozen=True)
class CloudLayout:
    """``points2``'s fields: the rgb field (``use_color``) and 16-byte packed points
    (``avoid_point_cloud_padding``)."""

    color: bool = True
    packed: bool = False


class PairOutputs(NamedTuple):
    """The messages of one pair by output name, in publishing order, and the arrays behind them."""

    messages: dict[str, Any]
    result: PairResult
    build_ms: float


def pair_outputs(
    predictor: StereoPredictor,
    left: np.ndarray,
    right: np.ndarray,
    header: Header,
    infos: tuple[CameraInfo | None, CameraInfo | None],
    selection: OutputSelection,
    layout: CloudLayout = CloudLayout(),
) -> PairOutputs:
    """The network's outputs for one rectified pair stamped ``header``, with the calibration
    ``infos`` (left, right) for the disparity's f and t and for depth and points."""
    start = time.perf_counter()
    result = run_pair(predictor, left, right, stereo_camera(*infos), selection)
    span = search_range(predictor.model.config.max_displacement, predictor.inference_scale)
    if selection.sgbm_fusion:  # SGBM's pixels reach its own range
        span = max(span, float(selection.sgbm_num_disparities))
    disparity, edge = output_messages(
        mark_invalid(result.disparity, result.invalid),
        result.edge,
        header,
        stereo_geometry(*infos),
        span,
    )
    messages: dict[str, Any] = {"disparity": disparity, "disparity_image": disparity.image}
    if edge is not None:
        messages["edge"] = edge
    if result.confidence is not None:
        messages["confidence"] = float_image(result.confidence, header)
    if result.depth is not None:
        messages["depth"] = float_image(result.depth, header)
    if result.points is not None:
        color = left if layout.color else None
        messages["points2"] = point_cloud_message(result.points, color, header, layout.packed)
    # the invalidation and the messages: what the pipeline's own stages did not time
    build_ms = (time.perf_counter() - start) * 1e3 - sum(result.timings_ms.values())
    return PairOutputs(messages, result, build_ms)
