# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Seeded fuzzing of every input path: each malformed input ends in an ``ImageError`` (the
node's counted rejection with a reason) or a valid result, never in another exception.

Image conversion, CompressedImage decoding, rectification from a camera_info and the
DisparityImage geometry it gives, and the synchroniser; a few hundred cases each, seconds in
all.
"""

import array

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from edgestereo_ros.ros.compressed import compressed_to_array
from edgestereo_ros.ros.conversions import ENCODINGS, image_to_array
from edgestereo_ros.stereo.camera import ImageError, stereo_geometry
from edgestereo_ros.stereo.rectification import Rectifier
from edgestereo_ros.stereo.sync import StereoSynchronizer

MAX_PIXELS = 4096
CASES = 400
ODD_VALUES = (0.0, -1.0, 1e-12, 1e12, float("nan"), float("inf"), -float("inf"))


def _bytes(rng: np.random.Generator, count: int) -> array.array:
    return array.array("B", rng.integers(0, 256, count, dtype=np.uint8).tobytes())


def _random_image(rng: np.random.Generator) -> Image:
    names = list(ENCODINGS) + ["", "rgb9", "32FC1", "yuv422", "bayer_xyzw8"]
    height = int(rng.choice([0, 1, 2, 7, 16, 33, 100_000]))
    width = int(rng.choice([0, 1, 3, 16, 31, 100_000]))
    step = int(
        rng.choice([0, width, 2 * width, 3 * width, 6 * width + 1, int(rng.integers(0, 400))])
    )
    length = int(
        rng.choice(
            [0, step * min(height, 40), step * min(height, 40) - 1, int(rng.integers(0, 3000))]
        )
    )
    msg = Image(
        height=height,
        width=width,
        encoding=str(rng.choice(names)),
        is_bigendian=int(rng.integers(0, 2)),
        step=step,
    )
    msg.data = _bytes(rng, max(0, min(length, 20_000)))
    return msg


def test_image_conversion_rejects_or_converts_every_malformed_message():
    rng = np.random.default_rng(0)
    converted = rejected = 0
    for _ in range(CASES):
        msg = _random_image(rng)
        try:
            pixels = image_to_array(msg, MAX_PIXELS, "/fuzz/image")
        except ImageError as exc:
            assert str(exc), "a rejection names its reason"
            rejected += 1
            continue
        assert pixels.shape[:2] == (msg.height, msg.width)
        converted += 1
    assert converted > 10 and rejected > 100


def _compressed(rng: np.random.Generator) -> CompressedImage:
    image = rng.integers(0, 256, (int(rng.integers(1, 40)), int(rng.integers(1, 40)), 3), np.uint8)
    codec = str(rng.choice(["jpeg", "png"]))
    encoded = cv2.imencode(f".{'jpg' if codec == 'jpeg' else 'png'}", image)[1].tobytes()
    cut = int(rng.integers(0, len(encoded) + 1))
    data = {
        0: encoded,
        1: encoded[:cut],
        2: encoded[:cut] + rng.integers(0, 256, 64, dtype=np.uint8).tobytes(),
        3: rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8).tobytes(),
        4: encoded[:20] + b"\xff" * int(rng.integers(0, 40)),
    }[int(rng.integers(0, 5))]
    formats = ["", f"rgb8; {codec} compressed bgr8", "16UC1; compressedDepth png", "jpeg", "??"]
    msg = CompressedImage(format=str(rng.choice(formats)))
    msg.data = array.array("B", data)
    return msg


def test_compressed_decoding_rejects_or_decodes_every_malformed_message():
    rng = np.random.default_rng(1)
    decoded = rejected = 0
    for _ in range(CASES):
        try:
            compressed_to_array(_compressed(rng), MAX_PIXELS, "/fuzz/image/compressed")
        except ImageError as exc:
            assert str(exc)
            rejected += 1
            continue
        decoded += 1
    assert decoded > 10 and rejected > 100


def _camera_info(rng: np.random.Generator, width: int, height: int) -> CameraInfo:
    def values(count: int, good: list[float]) -> list[float]:
        out = list(good)
        for i in rng.choice(count, int(rng.integers(0, 3)), replace=False):
            out[int(i)] = float(rng.choice(ODD_VALUES))
        return out

    info = CameraInfo(
        width=int(rng.choice([width, width, width + 1, 0])),
        height=int(rng.choice([height, height, height, 0])),
        distortion_model=str(
            rng.choice(["plumb_bob", "rational_polynomial", "equidistant", "", "fisheye9"])
        ),
        binning_x=int(rng.choice([0, 1, 2, 7])),
        binning_y=int(rng.choice([0, 1, 3])),
    )
    info.d = values(5, [float(v) for v in rng.normal(0, 0.1, 5)])
    info.k = values(9, [40.0, 0.0, width / 2, 0.0, 40.0, height / 2, 0.0, 0.0, 1.0])
    info.r = values(9, [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    info.p = values(
        12, [40.0, 0.0, width / 2, -4.0, 0.0, 40.0, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0]
    )
    info.roi.width = int(rng.choice([0, 0, width // 2]))
    info.roi.height = int(rng.choice([0, 0, height // 2]))
    return info


@pytest.mark.parametrize("seed", [2, 3])
def test_rectification_and_geometry_from_malformed_camera_infos(seed):
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (24, 32, 3), np.uint8)
    rectified = rejected = 0
    for _ in range(CASES // 2):
        left, right = (_camera_info(rng, 32, 24) for _ in range(2))
        geometry = stereo_geometry(left, right)
        assert all(np.isfinite(v) for v in geometry), f"non-finite geometry {geometry}"
        try:
            out = Rectifier()(image, left, "/fuzz/image_raw", "/fuzz/camera_info")
        except ImageError as exc:
            assert "/fuzz/camera_info" in str(exc)
            rejected += 1
            continue
        assert out.shape == image.shape
        rectified += 1
    assert rectified > 2 and rejected > 20


@pytest.mark.parametrize("approximate", [False, True])
def test_synchroniser_pairs_only_matching_stamps(approximate):
    rng = np.random.default_rng(4)
    tolerance = 5_000_000
    sync = StereoSynchronizer(
        queue_size=int(rng.integers(1, 6)), approximate=approximate, tolerance_s=0.005
    )
    pairs = 0
    for i in range(CASES * 2):
        stamp = int(rng.choice([0, int(rng.integers(0, 10**9)), 2**63 - 1, i * 33_000_000]))
        pair = sync.add(int(rng.integers(0, 2)), stamp, stamp)  # each frame is its own stamp
        if pair is not None:
            pairs += 1
            assert pair.stamp_ns == pair.left
            assert abs(pair.left - pair.right) <= (tolerance if approximate else 0)
    assert pairs > 0
