# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Rectification of raw camera images from their CameraInfo, as image_proc's rectify node does.

image_geometry's PinholeCameraModel undistorts with D, rotates with R and projects with P:
OpenCV's ``initUndistortRectifyMap`` for the ``plumb_bob`` and ``rational_polynomial`` models,
``fisheye.initUndistortRectifyMap`` for ``equidistant``, then a bilinear remap. The maps are
computed once per calibration. As in image_geometry, a CameraInfo whose D is empty or all zero
leaves the image untouched (whatever R and P say); unlike it, an all-zero R (an uncalibrated
driver's placeholder) is taken as the identity rather than handed to OpenCV.

Binned and ROI cameras rectify as image_geometry rectifies them: the maps are made for the
whole sensor at the binned resolution (the first rows of K and P divided by binning_x, the
second by binning_y), then cut to the ROI (given in unbinned sensor pixels, so divided by the
binning too) and shifted by its offset. A pixel of the ROI's rectified image whose source lies
outside the ROI is black.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from .camera import ImageError, framing

__all__ = ["DISTORTION_MODELS", "Calibration", "calibration", "Rectifier", "StereoRectifier"]

# model -> the numbers of coefficients D may hold: what OpenCV's undistortion takes for the
# pinhole models (image_geometry passes D through), 4 for the fisheye model
DISTORTION_MODELS = {
    "plumb_bob": (0, 4, 5, 8, 12, 14),
    "rational_polynomial": (0, 4, 5, 8, 12, 14),
    "equidistant": (0, 4),
}


class Calibration(NamedTuple):
    """What the maps depend on; equal calibrations share maps. ``width`` and ``height`` are the
    sensor's; ``roi`` (x, y, width, height) in its unbinned pixels, the whole sensor if none."""

    model: str
    width: int
    height: int
    k: tuple[float, ...]
    d: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]
    binning: tuple[int, int] = (1, 1)
    roi: tuple[int, int, int, int] = (0, 0, 0, 0)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the images this describes: the ROI, binned."""
        (bx, by), (_, _, w, h) = self.binning, self.roi
        return w // bx, h // by

    def describe(self) -> str:
        """The size in words, with the ROI and binning that make it."""
        (bx, by), (x, y, w, h) = self.binning, self.roi
        size = "{}x{}".format(*self.image_size)
        if (x, y, w, h) != (0, 0, self.width, self.height):
            size += f" (ROI {w}x{h}+{x}+{y}" + (
                f", binning {bx}x{by})" if (bx, by) != (1, 1) else ")"
            )
        elif (bx, by) != (1, 1):
            size += f" ({self.width}x{self.height} binned {bx}x{by})"
        return size

    @property
    def is_rectified(self) -> bool:
        """image_geometry's rule: no distortion coefficient is non-zero."""
        return not any(self.d)


def calibration(info, topic: str) -> Calibration:
    """The rectification data of a CameraInfo; ImageError naming ``topic`` if it cannot rectify."""
    model = info.distortion_model or "plumb_bob"
    d = tuple(float(v) for v in info.d)
    if model not in DISTORTION_MODELS:
        raise ImageError(
            "camera_info",
            f"{topic}: distortion_model '{model}' cannot be rectified here; expected one of "
            f"{', '.join(DISTORTION_MODELS)}",
        )
    if len(d) not in DISTORTION_MODELS[model]:
        raise ImageError(
            "camera_info",
            f"{topic}: {model} takes {' or '.join(map(str, DISTORTION_MODELS[model]))} "
            f"coefficients in D, got {len(d)}",
        )
    k, p = tuple(float(v) for v in info.k), tuple(float(v) for v in info.p)
    if k[0] == 0.0 or p[0] == 0.0 or info.width == 0 or info.height == 0:
        raise ImageError(
            "camera_info",
            f"{topic}: rectify needs K, P and the image size; K[0] = {k[0]}, P[0] = {p[0]}, size "
            f"{info.width}x{info.height}",
        )
    width, height = int(info.width), int(info.height)
    binning, roi = framing(info)
    x, y, w, h = roi
    if w == 0 or h == 0 or x + w > width or y + h > height:
        raise ImageError(
            "camera_info",
            f"{topic}: the ROI {w}x{h}+{x}+{y} does not lie within the {width}x{height} sensor",
        )
    if w < binning[0] or h < binning[1]:
        raise ImageError(
            "camera_info",
            f"{topic}: the ROI {w}x{h} is smaller than one {binning[0]}x{binning[1]} bin",
        )
    return Calibration(model, width, height, k, d, tuple(float(v) for v in info.r), p, binning, roi)


def _binned(matrix: np.ndarray, binning: tuple[int, int]) -> np.ndarray:
    """K or P for the binned sensor: the first row divided by binning_x, the second by binning_y."""
    return matrix / np.array([[binning[0]], [binning[1]], [1.0]])


def _maps(cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-point maps (integer source pixels, interpolation table index) for the ROI, binned."""
    bx, by = cal.binning
    k = _binned(np.reshape(cal.k, (3, 3)), cal.binning)
    r = np.reshape(cal.r, (3, 3))
    r = r if r.any() else np.eye(3)
    p = _binned(np.reshape(cal.p, (3, 4))[:, :3], cal.binning)
    size = (cal.width // bx, cal.height // by)
    if cal.model == "equidistant":
        d = np.asarray(cal.d or (0.0,) * 4, np.float64).reshape(4, 1)
        pixels, fractions = cv2.fisheye.initUndistortRectifyMap(k, d, r, p, size, cv2.CV_16SC2)
    else:
        pixels, fractions = cv2.initUndistortRectifyMap(
            k, np.asarray(cal.d, np.float64), r, p, size, cv2.CV_16SC2
        )
    x, y = cal.roi[0] // bx, cal.roi[1] // by
    w, h = cal.image_size
    if (x, y, w, h) == (0, 0) + size:
        return pixels, fractions
    window = (slice(y, y + h), slice(x, x + w))
    # OpenCV saturates far sources to the int16 range
    shifted = (pixels[window].astype(np.int32) - (x, y)).clip(-(2**15), 2**15 - 1)
    return shifted.astype(np.int16), np.ascontiguousarray(fractions[window])


class Rectifier:
    """Rectifies one camera's raw images; keeps the maps of the latest calibration.

    Safe to call from several inference threads: the calibration and its maps are read and
    replaced as one tuple.
    """

    def __init__(self) -> None:
        self._cached: tuple[Calibration, tuple[np.ndarray, np.ndarray]] | None = None

    def __call__(self, image: np.ndarray, info, image_topic: str, info_topic: str) -> np.ndarray:
        """``image`` (H x W or H x W x 3, as the conversions give it) rectified by ``info``."""
        if info is None:
            raise ImageError(
                "camera_info",
                f"{image_topic}: rectify needs {info_topic}, and none has arrived yet",
            )
        cal = calibration(info, info_topic)
        if (image.shape[1], image.shape[0]) != cal.image_size:
            raise ImageError(
                "camera_info",
                f"{image_topic} is {image.shape[1]}x{image.shape[0]} but {info_topic} describes "
                f"{cal.describe()}",
            )
        if cal.is_rectified:
            return image
        try:
            cached = self._cached
            if cached is None or cached[0] != cal:
                cached = self._cached = (cal, _maps(cal))
            return cv2.remap(
                np.ascontiguousarray(image),
                *cached[1],
                interpolation=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
            )
        except cv2.error as exc:
            raise ImageError(
                "camera_info", f"{image_topic}: OpenCV cannot rectify with {info_topic}: {exc}"
            ) from None


class StereoRectifier:
    """Both cameras of a pair, each with its own maps."""

    def __init__(self) -> None:
        self._cameras = (Rectifier(), Rectifier())

    def __call__(
        self, left: np.ndarray, right: np.ndarray, infos, image_topics, info_topics
    ) -> tuple[np.ndarray, np.ndarray]:
        """The pair rectified by (left info, right info); topics name the inputs in errors."""
        return tuple(
            camera(image, info, image_topic, info_topic)
            for camera, image, info, image_topic, info_topic in zip(
                self._cameras, (left, right), infos, image_topics, info_topics
            )
        )
