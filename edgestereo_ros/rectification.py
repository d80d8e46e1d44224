"""Rectification of raw camera images from their CameraInfo, as image_proc's rectify node does.

image_geometry's PinholeCameraModel undistorts with D, rotates with R and projects with P:
OpenCV's ``initUndistortRectifyMap`` for the ``plumb_bob`` and ``rational_polynomial`` models,
``fisheye.initUndistortRectifyMap`` for ``equidistant``, then a bilinear remap. The maps are
computed once per calibration. As in image_geometry, a CameraInfo whose D is empty or all zero
leaves the image untouched (whatever R and P say); unlike it, an all-zero R (an uncalibrated
driver's placeholder) is taken as the identity rather than handed to OpenCV.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import cv2
import numpy as np

from .conversions import ImageError

__all__ = ["DISTORTION_MODELS", "Calibration", "calibration", "Rectifier", "StereoRectifier"]

# model -> the numbers of coefficients D may hold: what OpenCV's undistortion takes for the
# pinhole models (image_geometry passes D through), 4 for the fisheye model
DISTORTION_MODELS = {"plumb_bob": (0, 4, 5, 8, 12, 14), "rational_polynomial": (0, 4, 5, 8, 12, 14), "equidistant": (0, 4)}


class Calibration(NamedTuple):
    """What the maps depend on; equal calibrations share maps."""

    model: str
    width: int
    height: int
    k: tuple[float, ...]
    d: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...]

    @property
    def is_rectified(self) -> bool:
        """image_geometry's rule: no distortion coefficient is non-zero."""
        return not any(self.d)


def calibration(info, topic: str) -> Calibration:
    """The rectification data of a CameraInfo; ImageError naming ``topic`` if it cannot rectify."""
    model = info.distortion_model or "plumb_bob"
    d = tuple(float(v) for v in info.d)
    if model not in DISTORTION_MODELS:
        raise ImageError("camera_info", f"{topic}: distortion_model '{model}' cannot be rectified here; expected one of {', '.join(DISTORTION_MODELS)}")
    if len(d) not in DISTORTION_MODELS[model]:
        raise ImageError("camera_info", f"{topic}: {model} takes {' or '.join(map(str, DISTORTION_MODELS[model]))} coefficients in D, got {len(d)}")
    k, p = tuple(float(v) for v in info.k), tuple(float(v) for v in info.p)
    if k[0] == 0.0 or p[0] == 0.0 or info.width == 0 or info.height == 0:
        raise ImageError("camera_info", f"{topic}: rectify needs K, P and the image size; K[0] = {k[0]}, P[0] = {p[0]}, size {info.width}x{info.height}")
    roi = info.roi
    if max(info.binning_x, 1) != 1 or max(info.binning_y, 1) != 1 or roi.x_offset or roi.y_offset or roi.width or roi.height:
        raise ImageError("camera_info", f"{topic}: rectify handles full-size, unbinned images only (binning {info.binning_x}x{info.binning_y}, "
                                        f"ROI {roi.width}x{roi.height}+{roi.x_offset}+{roi.y_offset}); rectify such a camera upstream with image_proc")
    return Calibration(model, int(info.width), int(info.height), k, d, tuple(float(v) for v in info.r), p)


def _maps(cal: Calibration) -> tuple[np.ndarray, np.ndarray]:
    k = np.reshape(cal.k, (3, 3))
    r = np.reshape(cal.r, (3, 3))
    r = r if r.any() else np.eye(3)
    p = np.reshape(cal.p, (3, 4))[:, :3]
    size = (cal.width, cal.height)
    if cal.model == "equidistant":
        d = np.asarray(cal.d or (0.0,) * 4, np.float64).reshape(4, 1)
        return cv2.fisheye.initUndistortRectifyMap(k, d, r, p, size, cv2.CV_16SC2)
    return cv2.initUndistortRectifyMap(k, np.asarray(cal.d, np.float64), r, p, size, cv2.CV_16SC2)


class Rectifier:
    """Rectifies one camera's raw images; keeps the maps of the latest calibration.

    Safe to call from several inference threads: the calibration and its maps are read and
    replaced as one tuple.
    """

    def __init__(self) -> None:
        self._cached: Optional[tuple[Calibration, tuple[np.ndarray, np.ndarray]]] = None

    def __call__(self, image: np.ndarray, info, image_topic: str, info_topic: str) -> np.ndarray:
        """``image`` (H x W or H x W x 3, as the conversions give it) rectified by ``info``."""
        if info is None:
            raise ImageError("camera_info", f"{image_topic}: rectify needs {info_topic}, and none has arrived yet")
        cal = calibration(info, info_topic)
        if (image.shape[1], image.shape[0]) != (cal.width, cal.height):
            raise ImageError("camera_info", f"{image_topic} is {image.shape[1]}x{image.shape[0]} but {info_topic} describes {cal.width}x{cal.height}")
        if cal.is_rectified:
            return image
        try:
            cached = self._cached
            if cached is None or cached[0] != cal:
                cached = self._cached = (cal, _maps(cal))
            return cv2.remap(np.ascontiguousarray(image), *cached[1], interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        except cv2.error as exc:
            raise ImageError("camera_info", f"{image_topic}: OpenCV cannot rectify with {info_topic}: {exc}") from None


class StereoRectifier:
    """Both cameras of a pair, each with its own maps."""

    def __init__(self) -> None:
        self._cameras = (Rectifier(), Rectifier())

    def __call__(self, left: np.ndarray, right: np.ndarray, infos, image_topics, info_topics) -> tuple[np.ndarray, np.ndarray]:
        """The pair rectified by (left info, right info); topics name the inputs in errors."""
        return tuple(camera(image, info, image_topic, info_topic)
                     for camera, image, info, image_topic, info_topic in zip(self._cameras, (left, right), infos, image_topics, info_topics))
