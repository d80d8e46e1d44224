# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Evaluation: disparity metrics, the StereoSGBM baseline and ``edgestereo eval``."""

from .evaluate import EvaluationTable, MethodResult, evaluate_pairs, open_pairs
from .metrics import (
    BAD_THRESHOLDS,
    DisparityMetrics,
    ErrorCounts,
    depth_steps,
    disparity_metrics,
    error_counts,
    right_occlusion,
    valid_mask,
)
from .sgbm import SGBM, fill_holes, num_disparities_for, sgbm_disparity

__all__ = [
    "BAD_THRESHOLDS",
    "DisparityMetrics",
    "ErrorCounts",
    "depth_steps",
    "disparity_metrics",
    "error_counts",
    "right_occlusion",
    "valid_mask",
    "SGBM",
    "fill_holes",
    "num_disparities_for",
    "sgbm_disparity",
    "EvaluationTable",
    "MethodResult",
    "evaluate_pairs",
    "open_pairs",
]
