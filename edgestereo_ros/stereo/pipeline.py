# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""One stereo pair to every output: the network, invalid pixels, depth and points (ROS-free).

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
    """What a pair is taken to beside its disparity: the node's publish_* and
    max_disparity_spread parameters, the bag's flags."""

    edge: bool = True
    depth: bool = False
    points: bool = False
    max_disparity_spread: float = 0.0

    @property
    def needs_camera(self) -> bool:
        return self.depth or self.points


class PairResult(NamedTuple):
    """The arrays of one pair, each H x W at the input's size, and the time each stage took."""

    disparity: np.ndarray  # px, every pixel as the network gave it
    invalid: np.ndarray | None  # bool, pixels marked invalid; None = every pixel valid
    edge: np.ndarray | None
    depth: np.ndarray | None  # m, NaN where invalid
    points: np.ndarray | None  # H x W x 3, m, NaN where invalid
    missing_camera: bool  # depth or points were asked for without a StereoCamera
    timings_ms: dict[str, float]  # "inference", and "depth/points2" where they were made


def _ms_since(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


def run_pair(
    predictor: StereoPredictor,
    left: np.ndarray,
    right: np.ndarray,
    camera: StereoCamera | None,
    selection: OutputSelection,
) -> PairResult:
    """The network on a rectified pair, then invalidation (``max_disparity_spread``) and,
    where ``selection`` asks and ``camera`` is known, depth and the point cloud."""
    start = time.perf_counter()
    disparity, edge = predictor.predict(left, right)
    timings = {"inference": _ms_since(start)}
    invalid = invalid_pixels(disparity, selection.max_disparity_spread)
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
        depth_map,
        points,
        selection.needs_camera and camera is None,
        timings,
    )
