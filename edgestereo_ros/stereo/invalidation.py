# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Marking the disparities a consumer should not trust: depth discontinuities, low confidence.

The network's estimate comes from a coarse grid, so at a depth discontinuity it passes through
the values between foreground and background: in a point cloud these are the "flying pixels"
strung between objects. Where the disparity spans more than ``max_spread`` pixels inside a
5 x 5 window, the pixel is marked invalid: a value below ``min_disparity`` in the
DisparityImage (its own convention) and NaN in ``points2``. Where ``min_confidence`` is set,
pixels whose confidence (the predictor's, in [0, 1]) lies below it are marked the same way.

What each spread keeps and how much it lowers bad-3 is measured by
``python bench/sparse_accuracy.py`` (README, "Depth, point clouds and depth discontinuities").
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["WINDOW", "INVALID_DISPARITY", "discontinuities", "invalid_pixels", "mark_invalid"]

WINDOW = 5
INVALID_DISPARITY = -1.0  # raw disparity written at invalid pixels: published as min_disparity - 1


def discontinuities(disparity: np.ndarray, max_spread: float) -> np.ndarray:
    """H x W bool: pixels whose WINDOW x WINDOW neighbourhood spans more than ``max_spread`` px."""
    if max_spread <= 0:
        raise ValueError(f"max_spread must be > 0 px, got {max_spread}")
    disparity = np.asarray(disparity, dtype=np.float32)
    kernel = np.ones((WINDOW, WINDOW), np.uint8)
    spread = cv2.dilate(disparity, kernel, borderType=cv2.BORDER_REPLICATE) - cv2.erode(
        disparity, kernel, borderType=cv2.BORDER_REPLICATE
    )
    return spread > np.float32(max_spread)


def invalid_pixels(
    disparity: np.ndarray,
    max_spread: float,
    confidence: np.ndarray | None = None,
    min_confidence: float = 0.0,
) -> np.ndarray | None:
    """The pixels ``max_disparity_spread`` and ``min_confidence`` mark, either rule (0 = off):
    ``discontinuities``, and ``confidence`` below ``min_confidence``; None = every pixel valid."""
    marked = [discontinuities(disparity, max_spread)] if max_spread > 0 else []
    if min_confidence > 0:
        if confidence is None:
            raise ValueError(f"min_confidence {min_confidence} needs the confidence map, got None")
        marked.append(np.asarray(confidence) < np.float32(min_confidence))
    return np.logical_or.reduce(marked) if marked else None


def mark_invalid(disparity: np.ndarray, invalid: np.ndarray | None) -> np.ndarray:
    """A copy of ``disparity`` holding INVALID_DISPARITY where ``invalid``;
    ``disparity`` itself when None."""
    if invalid is None:
        return disparity
    return np.where(invalid, np.float32(INVALID_DISPARITY), np.asarray(disparity, dtype=np.float32))
