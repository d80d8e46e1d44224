# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""One stereo pair to every output: the network, confidence, invalid pixels, depth and points
(ROS-free).

The node and ``edgestereo bag`` run each pair through ``run_pair``; they differ only in where the
results go (``outputs.pair_messages`` turns them into messages for both).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..model import StereoPredictor
from .invalidation import invalid_pixels
from .reprojection import StereoCamera, depth, reproject

__all__ = ["OutputSelection", "PairResult", "run_pair"]


@dataclass(frozen=True)
class OutputSelection:
    """What a pair is taken to beside its disparity: the node's publish_*,
    max_disparity_spread and min_confidence parameters, the bag's flags."""

    edge: bool = True
    depth: bool = False
    points: bool = False
    max_disparity_spread: float = 0.0
    confidence: bool = False
    min_confidence: float = 0.0  # 0 = off

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in [0, 1], got {self.min_confidence}")

    @property
    def needs_camera(self) -> bool:
        return self.depth or self.points

    @property
    def needs_confidence(self) -> bool:
        """Whether the network must give its confidence: to publish it, or to threshold it."""
        return self.confidence or self.min_confidence > 0


class PairResult(NamedTuple):
    """The arrays of one pair, each H x W at the input's size, and the time each stage took."""

    disparity: np.ndarray  # px, every pixel as the network gave it
    invalid: np.ndarray | None  # bool, pixels marked invalid; None = every pixel valid
    edge: np.ndarray | None
    confidence: np.ndarray | None  # in [0, 1]; None unless asked for as an output
    depth: np.ndarray | None  # m, NaN where invalid
    points: np.ndarray | None  # H x W x 3, m, NaN where invalid
    missing_camera: bool  # depth or points were asked for without a StereoCamera
    # "inference" (confidence included), and "depth/points2" where they were made
    timings_ms: dict[str, float]


def _ms_since(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


def run_pair(
    predictor: StereoPredictor,
    left: np.ndarray,
    right: np.ndarray,
    camera: StereoCamera | None,
    selection: OutputSelection,
) -> PairResult:
    """The network on a rectified pair (its confidence only where ``selection`` needs it), then
    invalidation (``max_disparity_spread``, ``min_confidence``) and, where ``selection`` asks and
    ``camera`` is known, depth and the point cloud."""
    start = time.perf_counter()
    if selection.needs_confidence:
        disparity, edge, confidence = predictor.predict(left, right, confidence=True)
    else:
        (disparity, edge), confidence = predictor.predict(left, right), None
    timings = {"inference": _ms_since(start)}
    invalid = invalid_pixels(
        disparity, selection.max_disparity_spread, confidence, selection.min_confidence
    )
    points = depth_map = None
    if selection.needs_camera and camera is not None:
        start = time.perf_counter()
        points = reproject(disparity, camera, invalid) if selection.points else None
        if selection.depth:
            depth_map = points[..., 2] if points is not None else depth(disparity, camera, invalid)
        timings["depth/points2"] = _ms_since(start)
    return PairResult(
        disparity,
        invalid,
        edge if selection.edge else None,
        confidence if selection.confidence else None,
        depth_map,
        points,
        selection.needs_camera and camera is None,
        timings,
    )
