"""sensor_msgs/CompressedImage -> numpy, as image_transport's ``compressed`` plugin sends them.

compressed_image_transport publishes ``<base topic>/compressed`` with ``format`` strings such
as ``"rgb8; jpeg compressed bgr8"`` or ``"mono16; png compressed mono16"`` (older publishers:
``"jpeg"``, ``"png"``). Colour is always encoded in OpenCV's BGR(A) order, so a decoded colour
image is turned into an RGB view here. The image size is read from the JPEG or PNG header
before anything is decoded, so an oversized image (or a decompression bomb) is refused at the
cost of a few bytes.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

import cv2
import numpy as np

from .conversions import ImageError

__all__ = ["COMPRESSED_SUFFIX", "CODECS", "CompressedFormat", "parse_format", "encoded_size", "check_compressed", "compressed_to_array"]

COMPRESSED_SUFFIX = "/compressed"  # image_transport: <base topic>/compressed
CODECS = ("jpeg", "png")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, extended, progressive, lossless...): C0-CF but DHT, JPG and DAC.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_STANDALONE = frozenset(range(0xD0, 0xD8)) | {0x01}  # RSTn and TEM carry no length


class CompressedFormat(NamedTuple):
    """What a ``format`` string says: the original encoding ('' if unknown) and the codec."""

    encoding: str
    codec: str


def parse_format(text: str, topic: str) -> CompressedFormat:
    """``"rgb8; jpeg compressed bgr8"`` -> ('rgb8', 'jpeg'); ``"png"`` -> ('', 'png')."""
    original, _, rest = text.partition(";")
    described = rest if rest else original
    words = described.strip().lower().split()
    codec = words[0] if words else ""
    if "compresseddepth" in text.lower().replace(" ", ""):
        raise ImageError("format", f"{topic}: format '{text}' is compressedDepth (a depth image), not a camera image")
    if codec not in CODECS:
        raise ImageError("format", f"{topic}: unsupported compressed format '{text}'; expected jpeg or png, as image_transport's compressed plugin writes")
    return CompressedFormat(original.strip() if rest else "", codec)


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
        (length,) = struct.unpack(">H", data[at + 2: at + 4])
        if marker in _JPEG_SOF:
            if at + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[at + 5: at + 9])
            return width, height
        if marker == 0xDA or length < 2:  # start of scan before any frame header
            break
        at += 2 + length
    raise ValueError("no JPEG frame header")


def encoded_size(data: memoryview, codec: str) -> tuple[int, int]:
    """(width, height) from a JPEG or PNG header; ValueError if the header is not there."""
    if codec == "png":
        if data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR" or len(data) < 24:
            raise ValueError("no PNG signature and IHDR chunk")
        return struct.unpack(">II", data[16:24])
    if data[:2] != b"\xff\xd8":
        raise ValueError("no JPEG start-of-image marker")
    return _jpeg_size(data)


def check_compressed(msg, max_pixels: int, topic: str) -> CompressedFormat:
    """The cheap checks of a CompressedImage (format, header, size) before it is decoded."""
    fmt = parse_format(msg.format, topic)
    data = memoryview(msg.data).cast("B")
    if not len(data):
        raise ImageError("empty", f"{topic}: empty CompressedImage (format '{msg.format}')")
    try:
        width, height = encoded_size(data, fmt.codec)
    except ValueError as exc:
        raise ImageError("decode", f"{topic}: data is not {fmt.codec} as format '{msg.format}' says ({exc}; {len(msg.data)} bytes)") from None
    if width == 0 or height == 0:
        raise ImageError("empty", f"{topic}: empty image ({width}x{height}) in the {fmt.codec} header")
    if width * height > max_pixels:
        raise ImageError("too large", f"{topic}: {width}x{height} = {width * height} pixels exceeds max_image_pixels = {max_pixels}")
    return fmt


def compressed_to_array(msg, max_pixels: int, topic: str) -> np.ndarray:
    """A CompressedImage as H x W (mono, uint8 or uint16) or H x W x 3 RGB array."""
    fmt = check_compressed(msg, max_pixels, topic)
    image = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError("decode", f"{topic}: cannot decode the {fmt.codec} data ({len(msg.data)} bytes, format '{msg.format}')")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 3:
        image = image[..., 2::-1]  # OpenCV's BGR(A) -> RGB, a view
    return image
