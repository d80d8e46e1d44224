# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Marking the disparities a consumer should not trust: depth discontinuities.

The network's estimate comes from a coarse grid, so at a depth discontinuity it passes through
the values between foreground and background: in a point cloud these are the "flying pixels"
strung between objects. Where the disparity spans more than ``max_spread`` pixels inside a
5 x 5 window, the pixel is marked invalid: a value below ``min_disparity`` in the
DisparityImage (its own convention) and NaN in ``points2``.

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


def invalid_pixels(disparity: np.ndarray, max_spread: float) -> np.ndarray | None:
    """``discontinuities`` for a ``max_disparity_spread`` setting: None (every pixel valid) at 0."""
    return discontinuities(disparity, max_spread) if max_spread > 0 else None


def mark_invalid(disparity: np.ndarray, invalid: np.ndarray | None) -> np.ndarray:
    """A copy of ``disparity`` holding INVALID_DISPARITY where ``invalid``;
    ``disparity`` itself when None."""
    if invalid is None:
        return disparity
    return np.where(invalid, np.float32(INVALID_DISPARITY), np.asarray(disparity, dtype=np.float32))
