# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Camera geometry of a rectified pair from CameraInfo fields, without ROS.

Reads any object with CameraInfo's fields (an rclpy message or a rosbags one), as
image_geometry's PinholeCameraModel does: P with the ROI and binning applied. DisparityImage's
f and t follow stereo_image_proc's DisparityNode.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "ImageError",
    "StereoGeometry",
    "Framing",
    "framing",
    "Projection",
    "projection",
    "has_projection",
    "stereo_geometry",
    "search_range",
]


class ImageError(ValueError):
    """An input image that cannot be used; ``kind`` is a short key for counting and throttling."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class StereoGeometry(NamedTuple):
    """``f`` (px) and ``t`` (baseline, m) from the right projection; ``cx_offset`` = cx_l - cx_r."""

    f: float = 0.0
    t: float = 0.0
    cx_offset: float = 0.0


class Projection(NamedTuple):
    """The rectified projection of the images as they arrive: P of a CameraInfo with its
    ROI and binning applied."""

    fx: float
    fy: float
    cx: float
    cy: float
    tx: float  # P[3]: -fx * baseline on the right camera of a pair
    width: int  # the image size this describes (0 if the CameraInfo gives none)
    height: int


class Framing(NamedTuple):
    """What part of the sensor a CameraInfo's images show: ``binning`` (x, y) and ``roi``
    (x, y, width, height) in unbinned sensor pixels."""

    binning: tuple[int, int]
    roi: tuple[int, int, int, int]


def framing(info: Any) -> Framing:
    """The ROI and binning of ``info`` as image_geometry reads them: binning 0 means 1, an
    all-zero ROI the whole sensor."""
    roi = (
        int(info.roi.x_offset),
        int(info.roi.y_offset),
        int(info.roi.width),
        int(info.roi.height),
    )
    return Framing(
        (max(int(info.binning_x), 1), max(int(info.binning_y), 1)),
        (0, 0, int(info.width), int(info.height)) if roi == (0, 0, 0, 0) else roi,
    )


def projection(info: Any) -> Projection:
    """P of ``info`` for images cropped to its ROI and binned by binning_x/y, as image_geometry's
    PinholeCameraModel does: the principal point moves by the ROI offset, then the first row
    divides by binning_x and the second by binning_y (``framing``)."""
    p = [float(v) for v in info.p]
    (bx, by), (x, y, width, height) = framing(info)
    return Projection(
        p[0] / bx, p[5] / by, (p[2] - x) / bx, (p[6] - y) / by, p[3] / bx, width // bx, height // by
    )


def has_projection(info: Any) -> bool:
    """Whether ``info`` has arrived with a usable P: fx non-zero and every entry finite."""
    return info is not None and info.p[0] != 0.0 and bool(np.isfinite(info.p).all())


def stereo_geometry(left_info: Any, right_info: Any) -> StereoGeometry:
    """f = P_right[0], t = -P_right[3] / P_right[0] (ROI and binning applied); zeros for
    what has not arrived with a usable P."""
    if not has_projection(right_info):
        return StereoGeometry()
    right = projection(right_info)
    cx_offset = projection(left_info).cx - right.cx if has_projection(left_info) else 0.0
    return StereoGeometry(right.fx, -right.tx / right.fx, float(cx_offset))


def search_range(max_displacement: int, inference_scale: float) -> float:
    """Disparities the 1/4-scale correlation covers, in input pixels: 4 * D_max / scale."""
    return 4.0 * max_displacement / inference_scale
