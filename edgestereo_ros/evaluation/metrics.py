# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Disparity accuracy: end-point error, bad-t and KITTI D1 over valid ground truth.

Valid ground truth is finite and > 0. bad-t is the percentage of valid pixels with
|d - d_gt| > t px (Middlebury); D1 the percentage with |d - d_gt| > 3 px and > 5 % of d_gt
(KITTI 2015, Menze and Geiger). Predictions must be dense: finite at every valid pixel.
Several pairs pool their pixels, as the KITTI devkit does. ``depth_steps`` marks the pixels near
a true depth discontinuity, where issue 20 found most of the bad-3 pixels of both real pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

__all__ = [
    "BAD_THRESHOLDS",
    "DisparityMetrics",
    "ErrorCounts",
    "valid_mask",
    "error_counts",
    "disparity_metrics",
    "depth_steps",
    "right_occlusion",
]

BAD_THRESHOLDS = (1.0, 2.0, 3.0)


class DisparityMetrics(NamedTuple):
    epe: float  # px
    bad1: float  # %
    bad2: float  # %
    bad3: float  # %
    d1: float  # %
    valid_pixels: int


@dataclass(frozen=True)
class ErrorCounts:
    """Sums over valid pixels from which the metrics follow; ``a + b`` pools two sets."""

    valid_pixels: int = 0
    abs_error_sum: float = 0.0
    bad: tuple[int, int, int] = (0, 0, 0)  # pixels with error above BAD_THRESHOLDS
    d1: int = 0

    def __add__(self, other: "ErrorCounts") -> "ErrorCounts":
        return ErrorCounts(
            self.valid_pixels + other.valid_pixels,
            self.abs_error_sum + other.abs_error_sum,
            tuple(a + b for a, b in zip(self.bad, other.bad)),
            self.d1 + other.d1,
        )

    def summary(self) -> DisparityMetrics:
        """Metrics in px and %; NaN when there is no valid pixel."""
        n = self.valid_pixels
        if n == 0:
            return DisparityMetrics(*([float("nan")] * 5), 0)
        percent = [100.0 * b / n for b in self.bad]
        return DisparityMetrics(self.abs_error_sum / n, *percent, 100.0 * self.d1 / n, n)


def valid_mask(gt: np.ndarray) -> np.ndarray:
    """Pixels with ground truth: finite and > 0."""
    gt = np.asarray(gt)
    with np.errstate(invalid="ignore"):
        return np.isfinite(gt) & (gt > 0)


def error_counts(pred: np.ndarray, gt: np.ndarray) -> ErrorCounts:
    """Error sums of one dense prediction against one ground-truth map of the same H x W."""
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ValueError(
            f"expected prediction and ground truth of one H x W shape, got {pred.shape} and "
            f"{gt.shape}"
        )
    valid = valid_mask(gt)
    p, g = pred[valid], gt[valid]
    holes = int(np.count_nonzero(~np.isfinite(p)))
    if holes:
        raise ValueError(
            f"prediction is not dense: {holes} non-finite pixels where ground truth is valid; "
            "fill holes first"
        )
    err = np.abs(p - g)
    return ErrorCounts(
        valid_pixels=int(g.size),
        abs_error_sum=float(err.sum()),
        bad=tuple(int(np.count_nonzero(err > t)) for t in BAD_THRESHOLDS),
        d1=int(np.count_nonzero((err > 3.0) & (err > 0.05 * g))),
    )


def disparity_metrics(pred: np.ndarray, gt: np.ndarray) -> DisparityMetrics:
    """EPE, bad-1/2/3 and D1 of one prediction (see the module docstring)."""
    return error_counts(pred, gt).summary()


def depth_steps(gt: np.ndarray, jump: float = 2.0, reach: int = 3) -> np.ndarray:
    """H x W bool: pixels within ``reach`` px (a square window) of a true depth step, a jump of
    more than ``jump`` px between two valid 4-neighbours of ``gt``."""
    if jump <= 0 or reach < 0:
        raise ValueError(f"jump must be > 0 px and reach >= 0 px, got {jump} and {reach}")
    known = np.where(valid_mask(gt), np.asarray(gt, dtype=np.float32), np.float32(np.nan))
    with np.errstate(invalid="ignore"):  # a pair with a NaN is never a step
        down = np.abs(known[1:] - known[:-1]) > jump
        right = np.abs(known[:, 1:] - known[:, :-1]) > jump
    steps = np.zeros(known.shape, np.uint8)
    steps[1:] |= down
    steps[:-1] |= down
    steps[:, 1:] |= right
    steps[:, :-1] |= right
    window = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    return cv2.dilate(steps, window, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0


def right_occlusion(gt: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """H x W bool: valid pixels of the left view that the right view cannot see, from the
    ground truth alone: each valid pixel is forward-warped to round(x - d) in its row, and one is
    hidden where its match falls outside the right image or a pixel more than ``margin`` px
    nearer lands on the same right pixel (a z-buffer, as the synthetic renderer composites)."""
    valid = valid_mask(gt)
    h, w = gt.shape
    d = np.where(valid, np.asarray(gt, dtype=np.float32), np.float32(0.0))
    x_right = np.round(np.arange(w, dtype=np.float32) - d).astype(np.int64)
    inside = valid & (x_right >= 0) & (x_right < w)
    rows = np.broadcast_to(np.arange(h)[:, None], (h, w))
    nearest = np.full((h, w), -np.inf, np.float32)
    np.maximum.at(nearest, (rows[inside], x_right[inside]), d[inside])
    seen = nearest[rows, np.clip(x_right, 0, w - 1)]
    return valid & (~inside | (seen > d + margin))
