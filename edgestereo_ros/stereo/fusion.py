# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""StereoSGBM's confident pixels, where the images support them, over the network's disparity:
the node's ``sgbm_fusion``, and the rule behind ``edgestereo adapt``'s proxy labels.

On real pairs the classical matcher's confident pixels are more accurate than the network near
depth steps, where most of the network's large errors lie (docs/MODEL.md, "Fusion with confident
SGBM"). A confident pixel (``evaluation/confident_sgbm.py``) is taken where it agrees with the
network within ``AGREEMENT_PX``, or where it explains the images clearly better: its photometric
error over an ``EVIDENCE_WINDOW`` square is below ``EVIDENCE_RATIO`` times the network's. A pair
where SGBM is confident on fewer than ``MIN_LABEL_FRACTION`` of the pixels keeps the network's
map, and the network fills the rest everywhere: occlusions, blank walls.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from ..evaluation.confident_sgbm import confident_sgbm
from ..evaluation.sgbm import num_disparities_for

__all__ = [
    "MIN_LABEL_FRACTION",
    "AGREEMENT_PX",
    "EVIDENCE_WINDOW",
    "EVIDENCE_RATIO",
    "RANGE_MARGIN",
    "sgbm_range",
    "window_photometric_error",
    "supported_labels",
    "fuse_confident_sgbm",
]

MIN_LABEL_FRACTION = 0.05  # of a pair's pixels: fewer confident SGBM pixels are not used
AGREEMENT_PX = 3.0  # confident pixels this close to the network's output are taken as they are
EVIDENCE_WINDOW = 9  # px: the square over which photometric errors are compared
EVIDENCE_RATIO = 0.6  # a disagreeing pixel must explain the images this much better
RANGE_MARGIN = 1.25  # SGBM's range covers the network's 99.5th percentile disparity times this
SSIM_WEIGHT = 0.85  # Monodepth's alpha, as training/self_supervision.py
SSIM_C1, SSIM_C2 = 0.01**2, 0.03**2


def sgbm_range(disparities: Sequence[np.ndarray], span: float) -> int:
    """SGBM's num_disparities for pairs the network gave ``disparities``: their 99.5th
    percentile times ``RANGE_MARGIN``, within the network's own search ``span`` (px)."""
    high = max(float(np.nanpercentile(d, 99.5)) for d in disparities)
    return num_disparities_for(min(RANGE_MARGIN * high, span))


def _unit_float(image: np.ndarray) -> np.ndarray:
    """H x W x C float32 in [0, 1] (C = 1 for mono), as the network reads images."""
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(image.dtype, 1.0)
    array = np.asarray(image, np.float32) / np.float32(scale)
    return array[..., None] if array.ndim == 2 else array


def _box3(image: np.ndarray) -> np.ndarray:
    """3 x 3 mean, reflect-padded as SSIM's window, keeping the channel axis."""
    return cv2.blur(image, (3, 3), borderType=cv2.BORDER_REFLECT_101).reshape(image.shape)


def _ssim(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per-pixel SSIM over 3 x 3 windows, as Monodepth computes it."""
    mu_x, mu_y = _box3(x), _box3(y)
    var_x, var_y = _box3(x * x) - mu_x**2, _box3(y * y) - mu_y**2
    cov = _box3(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)
    return np.clip(num / ((mu_x**2 + mu_y**2 + SSIM_C1) * (var_x + var_y + SSIM_C2)), -1.0, 1.0)


def window_photometric_error(
    left: np.ndarray, right: np.ndarray, disparity: np.ndarray
) -> np.ndarray:
    """SSIM + L1 error of the left view rebuilt from the right through ``disparity`` (bilinear,
    zeros outside), averaged over channels and ``EVIDENCE_WINDOW`` squares: the values of
    ``training.self_supervision.photometric_error``, with OpenCV on numpy for the node's time."""
    height, width = disparity.shape
    columns = np.arange(width, dtype=np.float32)[None, :] - disparity.astype(np.float32)
    rows = np.broadcast_to(np.arange(height, dtype=np.float32)[:, None], (height, width))
    target = _unit_float(left)
    warped = cv2.remap(
        _unit_float(right),
        columns,
        np.ascontiguousarray(rows),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    ).reshape(target.shape)
    error = SSIM_WEIGHT * (1.0 - _ssim(target, warped)) / 2.0
    error += (1.0 - SSIM_WEIGHT) * np.abs(target - warped)
    return cv2.blur(error.mean(-1), (EVIDENCE_WINDOW, EVIDENCE_WINDOW))


def supported_labels(
    left: np.ndarray, right: np.ndarray, labels: np.ndarray, base: np.ndarray
) -> np.ndarray:
    """``labels`` (NaN = none) less those that disagree with ``base`` without clearly explaining
    the images better than it; all NaN where fewer than ``MIN_LABEL_FRACTION`` have one."""
    labelled = np.isfinite(labels)
    if labelled.mean() < MIN_LABEL_FRACTION:
        return np.full_like(labels, np.nan)
    filled = np.where(labelled, labels, base).astype(np.float32)
    agree = np.abs(filled - base) <= AGREEMENT_PX
    error = window_photometric_error(left, right, base)
    better = window_photometric_error(left, right, filled) < EVIDENCE_RATIO * error
    return np.where(labelled & (agree | better), labels, np.float32(np.nan))


def _uint8(image: np.ndarray) -> np.ndarray:
    """The image as SGBM takes it: uint8 as it is, uint16 by its high byte, float [0, 1] x 255."""
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return (image >> 8).astype(np.uint8)
    return np.clip(np.rint(np.asarray(image, np.float32) * 255.0), 0, 255).astype(np.uint8)


def fuse_confident_sgbm(
    disparity: np.ndarray, left: np.ndarray, right: np.ndarray, num_disparities: int
) -> np.ndarray:
    """The network's ``disparity`` (px, H x W) with SGBM's supported confident pixels in its
    place, SGBM matching over ``num_disparities`` (a multiple of 16), or over the widest multiple
    of 16 below the image's width where that is less: SGBM matches no further. An image at most
    16 px wide keeps the network's map."""
    count = min(num_disparities, 16 * ((disparity.shape[1] - 1) // 16))
    if count < 16:
        return disparity
    left, right = _uint8(np.asarray(left)), _uint8(np.asarray(right))
    if left.ndim == 3 and left.shape[2] == 1:
        left, right = left[..., 0], right[..., 0]
    labels = supported_labels(left, right, confident_sgbm(left, right, count), disparity)
    return np.where(np.isfinite(labels), labels, disparity).astype(np.float32)
