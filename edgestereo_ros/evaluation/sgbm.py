# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The classical baseline: OpenCV StereoSGBM (Hirschmueller, TPAMI 2008) in MODE_SGBM_3WAY.

Holes (pixels SGBM leaves invalid) are filled as the Middlebury SDK does for sparse
submissions: each takes the smaller of its nearest valid neighbours to the left and to the
right on its row (the background side of an occlusion).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["fill_holes", "num_disparities_for", "sgbm_disparity", "SGBM"]


def fill_holes(
    disparity: np.ndarray, valid: np.ndarray | None = None, fallback: float = 0.0
) -> np.ndarray:
    """Fill invalid pixels with min(nearest valid left, nearest valid right) along each row.

    ``valid`` defaults to finite and > 0. A hole with valid pixels on one side only takes that
    side; rows without any valid pixel take ``fallback``.
    """
    disparity = np.asarray(disparity, dtype=np.float32)
    if disparity.ndim != 2:
        raise ValueError(f"fill_holes expects an H x W disparity map, got shape {disparity.shape}")
    if valid is None:
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(disparity) & (disparity > 0)
    h, w = disparity.shape
    cols = np.broadcast_to(np.arange(w), (h, w))
    left_idx = np.maximum.accumulate(np.where(valid, cols, -1), axis=1)  # last valid at or before x
    # first valid at or after x
    right_idx = np.minimum.accumulate(np.where(valid, cols, w)[:, ::-1], axis=1)[:, ::-1]
    left_val = np.where(
        left_idx >= 0, np.take_along_axis(disparity, np.clip(left_idx, 0, w - 1), axis=1), np.inf
    )
    right_val = np.where(
        right_idx < w, np.take_along_axis(disparity, np.clip(right_idx, 0, w - 1), axis=1), np.inf
    )
    filled = np.minimum(left_val, right_val)
    filled = np.where(np.isfinite(filled), filled, np.float32(fallback))
    return np.where(valid, disparity, filled).astype(np.float32)


def num_disparities_for(max_disparity: float) -> int:
    """The smallest multiple of 16 that covers disparities 0..max_disparity."""
    return 16 * max(1, math.ceil((math.floor(max_disparity) + 1) / 16))


class SGBM:
    """StereoSGBM_3WAY with Middlebury-style settings for colour images (cn = 3).

    P1 = 8 * 3 * block_size^2, P2 = 32 * 3 * block_size^2, uniqueness 10 %, disp12MaxDiff 1,
    speckle filter (windows of 100 px, range 2 px). ``num_disparities`` (a multiple of 16)
    must cover the scene's range: 64 suits the 741 x 500 Motorcycle pair; use
    ``num_disparities_for(max_disparity)`` elsewhere.
    """

    name = "StereoSGBM_3WAY"

    def __init__(
        self,
        num_disparities: int = 64,
        block_size: int = 5,
        min_disparity: int = 0,
        fill: bool = True,
    ) -> None:
        if num_disparities < 16 or num_disparities % 16:
            raise ValueError(
                f"num_disparities must be a positive multiple of 16, got {num_disparities}"
            )
        if block_size < 1 or block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and >= 1, got {block_size}")
        self.num_disparities, self.min_disparity, self.fill = num_disparities, min_disparity, fill
        self.matcher = cv2.StereoSGBM_create(
            minDisparity=min_disparity,
            numDisparities=num_disparities,
            blockSize=block_size,
            P1=8 * 3 * block_size**2,
            P2=32 * 3 * block_size**2,
            disp12MaxDiff=1,
            uniquenessRatio=10,
            speckleWindowSize=100,
            speckleRange=2,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )

    def __call__(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Rectified uint8 pair (H x W x 3 or H x W) -> float32 H x W disparity,
        holes filled if ``fill``."""
        left, right = np.ascontiguousarray(left), np.ascontiguousarray(right)
        if left.shape != right.shape or left.dtype != np.uint8 or left.ndim not in (2, 3):
            raise ValueError(
                f"SGBM expects two uint8 images of one shape, got {left.dtype} {left.shape} and "
                f"{right.dtype} {right.shape}"
            )
        # int16, disparity x 16; invalid < min_disparity * 16
        raw = self.matcher.compute(left, right)
        valid = raw >= self.min_disparity * 16
        disparity = raw.astype(np.float32) / 16.0
        if not self.fill:
            return np.where(valid, disparity, np.float32(np.nan))
        return fill_holes(disparity, valid, fallback=float(self.min_disparity))


def sgbm_disparity(
    left: np.ndarray,
    right: np.ndarray,
    num_disparities: int = 64,
    block_size: int = 5,
    fill: bool = True,
) -> np.ndarray:
    """One-shot ``SGBM(num_disparities, block_size, fill=fill)(left, right)``."""
    return SGBM(num_disparities, block_size, fill=fill)(left, right)
