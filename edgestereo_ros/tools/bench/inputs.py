# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""What the benches feed: sizes as given on the command line, the Middlebury Motorcycle pair
resized to them, and StereoSGBM's settings for it."""

from __future__ import annotations

import argparse

import numpy as np

__all__ = [
    "SGBM_BLOCK_SIZE",
    "parse_by",
    "parse_size",
    "motorcycle_pair",
    "sgbm_disparities_for",
]

MOTORCYCLE_WIDTH = 741  # numDisparities 64 covers the pair at this width
SGBM_BLOCK_SIZE = 5


def parse_by(text: str, what: str) -> tuple[int, int]:
    """``AxB`` -> (A, B) for an argparse type; ``what`` says in the error what was expected."""
    try:
        first, second = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    return first, second


def parse_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` -> (width, height), as an argparse type."""
    width, height = parse_by(text, "a size WIDTHxHEIGHT such as 640x480")
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f"sizes must be at least 16x16, got {text!r}")
    return width, height


def motorcycle_pair(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The Middlebury 2014 Motorcycle pair (scikit-image, 741 x 500) resized to
    width x height, RGB uint8."""
    import cv2

    from ...data.loaders import motorcycle

    sample = motorcycle()
    shrink = width <= sample["left"].shape[1] and height <= sample["left"].shape[0]
    interpolation = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    left, right = (
        cv2.resize(sample[side], (width, height), interpolation=interpolation)
        for side in ("left", "right")
    )
    return left, right


def sgbm_disparities_for(width: int) -> int:
    """SGBM numDisparities for the Motorcycle pair resized to ``width``: 64 at 741 px,
    scaled with the width."""
    from ...evaluation.sgbm import num_disparities_for

    return num_disparities_for(63 * width / MOTORCYCLE_WIDTH)
