# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The disparity reprojected to 3-D: depth (REP 118: metres, NaN where unknown) and points.

Geometry of a rectified pair (image_geometry's StereoCameraModel, OpenCV's Q matrix), with
``d`` the network's disparity in pixels (x_left - x_right) and ``T`` the baseline:

    Z = f_x * T / (d - (c_x^l - c_x^r)),   X = (u - c_x^l) * Z / f_x,   Y = (v - c_y^l) * Z / f_y

in the left camera's optical frame (the left image's ``frame_id``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .camera import has_projection, projection

__all__ = ["StereoCamera", "stereo_camera", "middlebury_camera", "depth", "reproject", "write_ply"]


class StereoCamera(NamedTuple):
    """The rectified left camera's intrinsics, the baseline (m) and c_x^l - c_x^r (px)."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    cx_offset: float


def stereo_camera(left_info: Any, right_info: Any) -> StereoCamera | None:
    """From both projection matrices P (ROI and binning applied); None until both have arrived
    with a usable P (``has_projection``) and a baseline."""
    if not (has_projection(left_info) and has_projection(right_info)) or right_info.p[3] == 0.0:
        return None
    left, right = projection(left_info), projection(right_info)
    return StereoCamera(
        left.fx, left.fy, left.cx, left.cy, -right.tx / right.fx, left.cx - right.cx
    )


def middlebury_camera(calib) -> StereoCamera:
    """The StereoCamera of a Middlebury 2014 ``calib.txt``
    (``data.loaders.MiddleburyCalib``; baseline in mm)."""
    cam0 = calib.cam0
    return StereoCamera(
        float(cam0[0, 0]),
        float(cam0[1, 1]),
        float(cam0[0, 2]),
        float(cam0[1, 2]),
        calib.baseline / 1000.0,
        -float(calib.doffs),
    )


def depth(
    disparity: np.ndarray, camera: StereoCamera, invalid: np.ndarray | None = None
) -> np.ndarray:
    """H x W disparity (px) -> H x W float32 Z (m, REP 118); NaN where ``invalid`` or where the
    corrected disparity is not positive (a point at or behind infinity)."""
    corrected = np.asarray(disparity, dtype=np.float32) - np.float32(camera.cx_offset)
    bad = ~(corrected > 0)
    if invalid is not None:
        bad |= invalid
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.float32(camera.fx * camera.baseline) / corrected
    z[bad] = np.nan
    return z


def reproject(
    disparity: np.ndarray, camera: StereoCamera, invalid: np.ndarray | None = None
) -> np.ndarray:
    """H x W disparity (px) -> H x W x 3 float32 points (m); NaN where ``depth`` is."""
    z = depth(disparity, camera, invalid)
    height, width = z.shape
    points = np.empty((height, width, 3), np.float32)
    points[..., 2] = z
    np.multiply(
        z,
        ((np.arange(width, dtype=np.float32) - np.float32(camera.cx)) / np.float32(camera.fx))[
            None, :
        ],
        out=points[..., 0],
    )
    np.multiply(
        z,
        ((np.arange(height, dtype=np.float32) - np.float32(camera.cy)) / np.float32(camera.fy))[
            :, None
        ],
        out=points[..., 1],
    )
    return points


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> int:
    """The finite points of H x W x 3 (or N x 3) ``points`` as a binary PLY (with uint8 RGB
    ``colors``); returns how many were written."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    keep = np.isfinite(points).all(axis=1)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.empty(int(keep.sum()), dtype=fields)
    for i, axis in enumerate("xyz"):
        vertices[axis] = points[keep, i]
    if colors is not None:
        rgb = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[keep]
        for i, channel in enumerate(("red", "green", "blue")):
            vertices[channel] = rgb[:, i]
    properties = "".join(
        f"property {'float' if kind == '<f4' else 'uchar'} {name}\n" for name, kind in fields
    )
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex "
        f"{len(vertices)}\n{properties}end_header\n"
    )
    with open(path, "wb") as out:
        out.write(header.encode("ascii"))
        out.write(vertices.tobytes())
    return len(vertices)
