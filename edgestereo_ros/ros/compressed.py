# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""sensor_msgs/CompressedImage -> numpy, as image_transport's ``compressed`` plugin sends them.

compressed_image_transport publishes ``<base topic>/compressed`` with ``format`` strings such
as ``"rgb8; jpeg compressed bgr8"`` or ``"mono16; png compressed "``. Like its decoder, this
one takes the codec from the data itself (jpeg or png), encoded colour is in OpenCV's BGR(A)
order and becomes an RGB view here, and ``format`` only has to not announce a
``compressedDepth`` image. The image size is read from the jpeg or png header before anything
is decoded, so an oversized image (or a decompression bomb) is refused at the cost of a few bytes.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np

from ..stereo.camera import ImageError

__all__ = [
    "COMPRESSED_SUFFIX",
    "codec_of",
    "encoded_size",
    "check_compressed",
    "decode_compressed",
    "compressed_to_array",
]

COMPRESSED_SUFFIX = "/compressed"  # image_transport: <base topic>/compressed
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_JPEG_SOI = b"\xff\xd8"
# JPEG start-of-frame markers (baseline, extended, progressive, lossless...): C0-CF but DHT,
# JPG and DAC.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_STANDALONE = frozenset(range(0xD0, 0xD8)) | {0x01}  # RSTn and TEM carry no length


def codec_of(data: memoryview) -> str:
    """'jpeg' or 'png' from the first bytes; '' for anything else."""
    if data[:8] == _PNG_SIGNATURE:
        return "png"
    return "jpeg" if data[:2] == _JPEG_SOI else ""


def _jpeg_size(data: memoryview) -> tuple[int, int]:
    at = 2
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            break
        marker = data[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if marker in _JPEG_STANDALONE:
            at += 2
            continue
        (length,) = struct.unpack(">H", data[at + 2 : at + 4])
        if marker in _JPEG_SOF:
            if at + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[at + 5 : at + 9])
            return width, height
        if marker == 0xDA or length < 2:  # start of scan before any frame header
            break
        at += 2 + length
    raise ValueError("no JPEG frame header")


def encoded_size(data: memoryview, codec: str) -> tuple[int, int]:
    """(width, height) from a JPEG or PNG header; ValueError if the header is not there."""
    if codec == "png":
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise ValueError("no PNG IHDR chunk")
        return struct.unpack(">II", data[16:24])
    return _jpeg_size(data)


def check_compressed(msg, max_pixels: int, topic: str) -> tuple[int, int]:
    """The cheap checks of a CompressedImage (format, codec, header, size) before it is decoded;
    returns its (width, height)."""
    if "compresseddepth" in msg.format.lower().replace(" ", ""):
        raise ImageError(
            "format",
            f"{topic}: format '{msg.format}' is compressedDepth (a depth image), not a camera "
            "image",
        )
    data = memoryview(msg.data).cast("B")
    if not len(data):
        raise ImageError("empty", f"{topic}: empty CompressedImage (format '{msg.format}')")
    codec = codec_of(data)
    if not codec:
        raise ImageError(
            "format",
            f"{topic}: the data is neither jpeg nor png (format '{msg.format}', {len(data)} "
            "bytes), the codecs of image_transport's compressed plugin",
        )
    try:
        width, height = encoded_size(data, codec)
    except ValueError as exc:
        raise ImageError(
            "decode",
            f"{topic}: broken {codec} header ({exc}; {len(data)} bytes, format '{msg.format}')",
        ) from None
    if width == 0 or height == 0:
        raise ImageError("empty", f"{topic}: empty image ({width}x{height}) in the {codec} header")
    if width * height > max_pixels:
        raise ImageError(
            "too large",
            f"{topic}: {width}x{height} = {width * height} pixels exceeds max_image_pixels = "
            f"{max_pixels}",
        )
    return width, height


def decode_compressed(msg, topic: str) -> np.ndarray:
    """A CompressedImage that passed ``check_compressed`` as H x W (mono, uint8 or uint16)
    or H x W x 3 RGB array."""
    try:
        image = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise ImageError(
            "decode",
            f"{topic}: OpenCV cannot decode the image ({len(msg.data)} bytes, format "
            f"'{msg.format}'): {exc}",
        ) from None
    if image is None:
        raise ImageError(
            "decode",
            f"{topic}: cannot decode the {codec_of(memoryview(msg.data).cast('B'))} data "
            f"({len(msg.data)} bytes, format '{msg.format}')",
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 3:
        image = image[..., 2::-1]  # OpenCV's BGR(A) -> RGB, a view
    return image


def compressed_to_array(msg, max_pixels: int, topic: str) -> np.ndarray:
    """``check_compressed``, then ``decode_compressed``."""
    check_compressed(msg, max_pixels, topic)
    return decode_compressed(msg, topic)
