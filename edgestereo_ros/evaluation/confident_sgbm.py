# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""StereoSGBM_3WAY's confident pixels: ``edgestereo adapt``'s proxy labels and the node's
``sgbm_fusion``.

Tonioni et al. (ICCV 2017) adapt a stereo network to a new domain on the confident pixels of
a classical matcher. Here a pixel is kept when SGBM passes its uniqueness test there (no hole
is filled), the left view's disparity agrees with a second SGBM run that matches from the
right view (a left-right consistency check), and SGBM's block holds some signal: on a blank
wall SGBM returns smooth, confident and wrong values that both tests pass.
"""

from __future__ import annotations

import cv2
import numpy as np

from .sgbm import SGBM

__all__ = [
    "LEFT_RIGHT_MAX_DIFF",
    "MIN_TEXTURE",
    "left_right_consistent",
    "right_view_disparity",
    "textured",
    "confident_sgbm",
]

LEFT_RIGHT_MAX_DIFF = 1.0  # px
MIN_TEXTURE = 1.0  # grey levels: standard deviation of SGBM's block below which it sees no signal
BLOCK_SIZE = 5  # the matcher's blockSize, and the window the texture test looks at


def textured(
    image: np.ndarray, block: int = BLOCK_SIZE, min_std: float = MIN_TEXTURE
) -> np.ndarray:
    """Pixels whose ``block`` x ``block`` neighbourhood has a grey-level standard deviation of
    at least ``min_std``."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    grey = grey.astype(np.float32)
    mean = cv2.blur(grey, (block, block))
    variance = cv2.blur(grey * grey, (block, block)) - mean * mean
    return variance >= min_std**2


def left_right_consistent(
    left_disp: np.ndarray, right_disp: np.ndarray, max_diff: float = LEFT_RIGHT_MAX_DIFF
) -> np.ndarray:
    """Left pixels whose disparity d is finite, lands inside the right view at x - d, and is
    within ``max_diff`` of the right view's disparity there."""
    h, w = left_disp.shape
    cols = np.arange(w)[None, :]
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(left_disp)
        target = np.rint(cols - np.where(finite, left_disp, 0)).astype(np.int64)
        inside = finite & (target >= 0) & (target < w)
        seen = np.take_along_axis(right_disp, np.clip(target, 0, w - 1), axis=1)
        return inside & (np.abs(left_disp - seen) <= max_diff)


def right_view_disparity(matcher: SGBM, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Disparity of the right view (right x matches left x + d): SGBM on the mirrored pair."""
    return matcher(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))[
        :, ::-1
    ]


def confident_sgbm(left: np.ndarray, right: np.ndarray, num_disparities: int) -> np.ndarray:
    """float32 H x W disparity of the confident SGBM pixels, NaN elsewhere."""
    matcher = SGBM(num_disparities, BLOCK_SIZE, fill=False)
    left_disp = matcher(left, right)
    consistent = left_right_consistent(left_disp, right_view_disparity(matcher, left, right))
    return np.where(consistent & textured(left), left_disp, np.float32(np.nan)).astype(np.float32)
