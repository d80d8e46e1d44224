# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""sensor_msgs/Image <-> numpy without cv_bridge, and the output messages of a stereo pair.

Decoding reads any object with the Image fields (an rclpy message or a rosbags one) and
returns numpy views of its buffer where the layout allows (no copy for row padding, BGR
order or a native-endian 16-bit image); Bayer mosaics are demosaiced to RGB, as cv_bridge does
(OpenCV's bilinear demosaicing). DisparityImage fields follow stereo_image_proc's
DisparityNode: ``Z = f * T / d``, ``d`` corrected for the principal-point offset of the pair.
"""

from __future__ import annotations

import array
import sys
from typing import NamedTuple

import cv2
import numpy as np
from sensor_msgs.msg import Image, RegionOfInterest
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from ..stereo.camera import ImageError, StereoGeometry

__all__ = [
    "MAX_IMAGE_PIXELS",
    "ImageLayout",
    "ENCODINGS",
    "DELTA_D",
    "validate_image",
    "image_to_array",
    "validate_pair",
    "validate_sizes",
    "float_image",
    "disparity_message",
    "output_messages",
]

# DisparityImage.delta_d: the network regresses continuous disparities; report the 1/16 px
# increment stereo_image_proc reports for SGBM, so consumers that size bins from it work.
DELTA_D = 1.0 / 16.0
MAX_IMAGE_PIXELS = 3840 * 2160  # default limit: 4K UHD


class Encoding(NamedTuple):
    channels: int
    dtype: str
    order: tuple[int, int, int] | None  # source channels that give R, G, B; None for mono
    demosaic: int | None = None  # Bayer mosaics: the OpenCV conversion to RGB


# ROS names a mosaic by its first row and column (rggb: R at (0, 0)); OpenCV by the second row's
# second and third pixels, so ROS rggb is OpenCV's BG (as cv_bridge maps them).
_BAYER = {
    "rggb": cv2.COLOR_BayerBG2RGB,
    "bggr": cv2.COLOR_BayerRG2RGB,
    "gbrg": cv2.COLOR_BayerGR2RGB,
    "grbg": cv2.COLOR_BayerGB2RGB,
}

ENCODINGS: dict[str, Encoding] = {
    "mono8": Encoding(1, "u1", None),
    "8UC1": Encoding(1, "u1", None),
    "mono16": Encoding(1, "u2", None),
    "16UC1": Encoding(1, "u2", None),
    "rgb8": Encoding(3, "u1", (0, 1, 2)),
    "bgr8": Encoding(3, "u1", (2, 1, 0)),
    "8UC3": Encoding(3, "u1", (2, 1, 0)),  # OpenCV channel order, as cv_bridge assumes
    "rgba8": Encoding(4, "u1", (0, 1, 2)),
    "bgra8": Encoding(4, "u1", (2, 1, 0)),
    **{
        f"bayer_{pattern}{bits}": Encoding(1, dtype, None, code)
        for pattern, code in _BAYER.items()
        for bits, dtype in ((8, "u1"), (16, "u2"))
    },
}


class ImageLayout(NamedTuple):
    height: int
    width: int
    step: int
    encoding: Encoding


def validate_image(msg, max_pixels: int, topic: str) -> ImageLayout:
    """Check an Image's metadata against its buffer; raises ImageError naming ``topic``."""
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    encoding = ENCODINGS.get(msg.encoding)
    if encoding is None:
        raise ImageError(
            "encoding",
            f"{topic}: unsupported encoding '{msg.encoding}'; expected one of "
            f"{', '.join(ENCODINGS)}",
        )
    if height == 0 or width == 0:
        raise ImageError("empty", f"{topic}: empty image ({width}x{height})")
    if height * width > max_pixels:
        raise ImageError(
            "too large",
            f"{topic}: {width}x{height} = {width * height} pixels exceeds max_image_pixels = "
            f"{max_pixels}",
        )
    row_bytes = width * encoding.channels * np.dtype(encoding.dtype).itemsize
    if step < row_bytes:
        raise ImageError(
            "step",
            f"{topic}: step {step} is smaller than width x bytes per pixel = {row_bytes} "
            f"({msg.encoding})",
        )
    if len(msg.data) != step * height:
        raise ImageError(
            "data length",
            f"{topic}: data holds {len(msg.data)} bytes, expected step x height = {step * height}",
        )
    return ImageLayout(height, width, step, encoding)


def image_to_array(msg, max_pixels: int, topic: str) -> np.ndarray:
    """An Image as H x W (mono) or H x W x 3 RGB numpy array; a view of ``msg.data`` if possible."""
    height, width, step, encoding = validate_image(msg, max_pixels, topic)
    itemsize = np.dtype(encoding.dtype).itemsize
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[
        :, : width * encoding.channels * itemsize
    ]
    if itemsize > 1:
        rows = rows.view(np.dtype(encoding.dtype).newbyteorder(">" if msg.is_bigendian else "<"))
        if not rows.dtype.isnative:
            rows = rows.astype(rows.dtype.newbyteorder("="))
    if encoding.demosaic is not None:
        return cv2.cvtColor(np.ascontiguousarray(rows), encoding.demosaic)  # H x W x 3 RGB, a copy
    if encoding.order is None:
        return rows
    pixels = rows.reshape(height, width, encoding.channels)  # [H, W, C]
    if encoding.order == (0, 1, 2):
        return pixels[..., :3]
    return pixels[..., 2::-1]  # BGR(A) -> RGB, a negative-stride view


def validate_pair(left: np.ndarray, right: np.ndarray, left_topic: str, right_topic: str) -> None:
    validate_sizes(
        (left.shape[1], left.shape[0]), (right.shape[1], right.shape[0]), left_topic, right_topic
    )


def validate_sizes(
    left: tuple[int, int], right: tuple[int, int], left_topic: str, right_topic: str
) -> None:
    """(width, height) of the two images of a pair: a stereo pair has one size."""
    if left != right:
        raise ImageError(
            "size mismatch",
            f"{left_topic} is {left[0]}x{left[1]} but {right_topic} is {right[0]}x{right[1]}: a "
            "stereo pair has one size",
        )


def float_image(values: np.ndarray, header: Header) -> Image:
    """A float32 H x W array as a 32FC1 Image (one copy into the message buffer)."""
    values = np.ascontiguousarray(values, dtype=np.float32)
    data = array.array("B")
    data.frombytes(values.data.cast("B"))
    msg = Image(
        header=header,
        height=values.shape[0],
        width=values.shape[1],
        encoding="32FC1",
        is_bigendian=sys.byteorder == "big",
        step=values.shape[1] * 4,
    )
    msg.data = data
    return msg


def disparity_message(
    disp: np.ndarray, header: Header, geometry: StereoGeometry, search_range: float
) -> DisparityImage:
    """DisparityImage for a network map in pixels (x_left - x_right),
    searched over [0, search_range].

    Like stereo_image_proc, ``d' = d - (cx_l - cx_r)`` so that ``Z = f * T / d'`` holds; the
    network gives a finite value at every pixel, so the valid window is the whole image.
    """
    if geometry.cx_offset != 0.0:
        disp = disp - np.float32(geometry.cx_offset)
    height, width = disp.shape
    return DisparityImage(
        header=header,
        image=float_image(disp, header),
        f=geometry.f,
        t=geometry.t,
        valid_window=RegionOfInterest(
            x_offset=0, y_offset=0, height=height, width=width, do_rectify=False
        ),
        min_disparity=float(-geometry.cx_offset),
        max_disparity=float(search_range - geometry.cx_offset),
        delta_d=DELTA_D,
    )


def output_messages(
    disp: np.ndarray,
    edge: np.ndarray | None,
    header: Header,
    geometry: StereoGeometry,
    search_range: float,
) -> tuple[DisparityImage, Image | None]:
    """The ``disparity`` message (its ``image`` is also ``disparity_image``)
    and the ``edge`` image."""
    return disparity_message(disp, header, geometry, search_range), (
        float_image(edge, header) if edge is not None else None
    )
