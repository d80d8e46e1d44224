# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""One stereo pair to every output: the network, its fusion with confident SGBM pixels,
confidence, invalid pixels, depth and points (ROS-free).

The node and ``edgestereo bag`` run each pair through ``run_pair``; they differ only in where the
results go (``outputs.pair_messages`` turns them into messages for both).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..model import StereoPredictor
from .camera import search_range
from .fusion import fuse_confident_sgbm, sgbm_range
from .invalidation import invalid_pixels
from .reprojection import StereoCamera, depth, reproject

__all__ = ["OutputSelection", "PairResult", "fuse_with_sgbm", "run_pair"]


@dataclass(frozen=True)
class OutputSelection:
    """What a pair is taken to beside its disparity: the node's publish_*, sgbm_fusion,
    max_disparity_spread and min_confidence parameters, the bag's flags."""

    edge: bool = True
    depth: bool = False
    points: bool = False
    max_disparity_spread: float = 0.0
    confidence: bool = False
    min_confidence: float = 0.0  # 0 = off
    sgbm_fusion: bool = False
    sgbm_num_disparities: int = 0  # SGBM's range for the fusion; 0 = from the network's output

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in [0, 1], got {self.min_confidence}")
        if self.sgbm_num_disparities < 0 or self.sgbm_num_disparities % 16:
            raise ValueError(
                "sgbm_num_disparities must be 0 (from the network's output) or a positive "
                f"multiple of 16, got {self.sgbm_num_disparities}"
            )

    @property
    def needs_camera(self) -> bool:
        return self.depth or self.points

    @property
    def needs_confidence(self) -> bool:
        """Whether the network must give its confidence: to publish it, or to threshold it."""
        return self.confidence or self.min_confidence > 0


class PairResult(NamedTuple):
    """The arrays of one pair, each H x W at the input's size, and the time each stage took."""

    disparity: np.ndarray  # px, every pixel as the network gave it (or the fusion made it)
    invalid: np.ndarray | None  # bool, pixels marked invalid; None = every pixel valid
    edge: np.ndarray | None
    confidence: np.ndarray | None  # in [0, 1]; None unless asked for as an output
    depth: np.ndarray | None  # m, NaN where invalid
    points: np.ndarray | None  # H x W x 3, m, NaN where invalid
    missing_camera: bool  # depth or points were asked for without a StereoCamera
    # "inference" (confidence included), and "sgbm_fusion", "depth/points2" where they ran
    timings_ms: dict[str, float]


def _ms_since(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


def fuse_with_sgbm(
    predictor: StereoPredictor,
    disparity: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    num_disparities: int = 0,
) -> np.ndarray:
    """``predictor``'s ``disparity`` of a pair with SGBM's supported confident pixels in its
    place (``fusion.py``); SGBM's range ``num_disparities``, 0 = from the disparity itself."""
    span = search_range(predictor.model.config.max_displacement, predictor.inference_scale)
    count = num_disparities or sgbm_range([disparity], span)
    return fuse_confident_sgbm(disparity, left, right, count)


def run_pair(
    predictor: StereoPredictor,
    left: np.ndarray,
    right: np.ndarray,
    camera: StereoCamera | None,
    selection: OutputSelection,
) -> PairResult:
    """The network on a rectified pair (its confidence only where ``selection`` needs it), its
    fusion with confident SGBM pixels where ``selection`` asks, then invalidation
    (``max_disparity_spread``, ``min_confidence``) and, where ``selection`` asks and ``camera`` is
    known, depth and the point cloud."""
    start = time.perf_counter()
    if selection.needs_confidence:
        disparity, edge, confidence = predictor.predict(left, right, confidence=True)
    else:
        (disparity, edge), confidence = predictor.predict(left, right), None
    timings = {"inference": _ms_since(start)}
    if selection.sgbm_fusion:
        start = time.perf_counter()
        disparity = fuse_with_sgbm(
            predictor, disparity, left, right, selection.sgbm_num_disparities
        )
        timings["sgbm_fusion"] = _ms_since(start)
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
