# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Image <-> numpy for every supported encoding and layout; DisparityImage fields."""

import cv2
import numpy as np
import pytest
from conftest import BASELINE_M, CX_LEFT, CX_RIGHT, F_PX, camera_info, image_msg
from skimage.data import stereo_motorcycle
from std_msgs.msg import Header

from edgestereo_ros.ros.conversions import (
    DELTA_D,
    disparity_message,
    float_image,
    image_to_array,
    validate_pair,
)
from edgestereo_ros.stereo.camera import ImageError, StereoGeometry, stereo_geometry

TOPIC = "/stereo/left/image_rect"
RNG = np.random.default_rng(0)
RGB = RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)
MONO8 = RNG.integers(0, 256, (5, 7), dtype=np.uint8)
MONO16 = RNG.integers(0, 65536, (5, 7), dtype=np.uint16)
ALPHA = np.full((5, 7, 1), 200, np.uint8)

# encoding -> (pixels as sent, the array expected back)
CASES = {
    "rgb8": (RGB, RGB),
    "bgr8": (RGB[..., ::-1], RGB),
    "8UC3": (RGB[..., ::-1], RGB),
    "rgba8": (np.concatenate([RGB, ALPHA], axis=2), RGB),
    "bgra8": (np.concatenate([RGB[..., ::-1], ALPHA], axis=2), RGB),
    "mono8": (MONO8, MONO8),
    "8UC1": (MONO8, MONO8),
    "mono16": (MONO16, MONO16),
    "16UC1": (MONO16, MONO16),
}


@pytest.mark.parametrize("pad", [0, 5])
@pytest.mark.parametrize("encoding", sorted(CASES))
def test_every_encoding_decodes(encoding, pad):
    sent, expected = CASES[encoding]
    decoded = image_to_array(image_msg(sent, encoding, 0, pad=pad), 10_000, TOPIC)
    assert decoded.shape == expected.shape and decoded.dtype == expected.dtype
    np.testing.assert_array_equal(decoded, expected)


def _mosaic(rgb: np.ndarray, pattern: str) -> np.ndarray:
    """One colour sample per pixel, laid out as the ROS name reads: rggb = R G on even
    rows, G B on odd ones."""
    mosaic = np.empty(rgb.shape[:2], rgb.dtype)
    for (dy, dx), colour in zip(((0, 0), (0, 1), (1, 0), (1, 1)), pattern):
        mosaic[dy::2, dx::2] = rgb[dy::2, dx::2, "rgb".index(colour)]
    return mosaic


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_mosaics_demosaic_to_the_scene_colours(pattern, bits):
    scene = cv2.GaussianBlur(stereo_motorcycle()[0][:96, :128], (0, 0), 2.0)
    scene = scene.astype(np.uint16) * 257 if bits == 16 else scene
    decoded = image_to_array(
        image_msg(_mosaic(scene, pattern), f"bayer_{pattern}{bits}", 0, pad=6), 10**6, TOPIC
    )
    assert decoded.shape == scene.shape and decoded.dtype == scene.dtype
    inner = (slice(4, -4), slice(4, -4))
    error = np.abs(decoded.astype(float) - scene)[inner].mean() / (257 if bits == 16 else 1)
    swapped = np.abs(decoded[..., ::-1].astype(float) - scene)[inner].mean() / (
        257 if bits == 16 else 1
    )
    assert error < 1.0 and swapped > 10 * error  # the right colours, not red and blue exchanged


@pytest.mark.parametrize("encoding", ["mono16", "16UC1"])
def test_big_endian_16_bit(encoding):
    decoded = image_to_array(image_msg(MONO16, encoding, 0, pad=2, bigendian=True), 10_000, TOPIC)
    assert decoded.dtype.isnative
    np.testing.assert_array_equal(decoded, MONO16)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "mono16", "bgra8"])
def test_decoding_is_zero_copy(encoding):
    msg = image_msg(CASES[encoding][0], encoding, 0, pad=3)
    decoded = image_to_array(msg, 10_000, TOPIC)
    assert np.shares_memory(decoded, np.frombuffer(msg.data, np.uint8))


def _bad(**fields):
    msg = image_msg(RGB, "rgb8", 0)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize(
    "msg, kind, words",
    [
        (_bad(encoding="yuv422"), "encoding", ["yuv422", "rgb8"]),
        (_bad(height=0, width=0, step=0, data=b""), "empty", ["empty"]),
        (_bad(step=20, data=bytes(20 * 5)), "step", ["step 20", "21"]),
        (_bad(data=bytes(10)), "data length", ["10 bytes", "105"]),
        (
            image_msg(np.zeros((100, 200), np.uint8), "mono8", 0),
            "too large",
            ["20000", "max_image_pixels = 10000"],
        ),
    ],
)
def test_bad_images_raise_with_the_topic_and_the_reason(msg, kind, words):
    with pytest.raises(ImageError) as info:
        image_to_array(msg, 10_000, TOPIC)
    assert info.value.kind == kind
    assert TOPIC in str(info.value)
    for word in words:
        assert word in str(info.value)


def test_pair_size_mismatch_names_both_topics():
    with pytest.raises(ImageError, match="left.* 7x5 .*right.* 8x5") as info:
        validate_pair(np.zeros((5, 7)), np.zeros((5, 8)), "/left", "/right")
    assert info.value.kind == "size mismatch"


def test_float_image_round_trip():
    values = RNG.random((4, 6), dtype=np.float32)
    header = Header(frame_id="cam")
    msg = float_image(values, header)
    assert (msg.encoding, msg.height, msg.width, msg.step, msg.header.frame_id) == (
        "32FC1",
        4,
        6,
        24,
        "cam",
    )
    dtype = np.dtype(np.float32).newbyteorder(">" if msg.is_bigendian else "<")
    np.testing.assert_array_equal(np.frombuffer(msg.data, dtype).reshape(4, 6), values)


def test_geometry_from_camera_info():
    left, right = camera_info(0, CX_LEFT, 0.0), camera_info(0, CX_RIGHT, -F_PX * BASELINE_M)
    geometry = stereo_geometry(left, right)
    assert geometry == pytest.approx(StereoGeometry(F_PX, BASELINE_M, CX_LEFT - CX_RIGHT))
    assert stereo_geometry(None, None) == StereoGeometry(0.0, 0.0, 0.0)
    assert stereo_geometry(None, right) == pytest.approx(StereoGeometry(F_PX, BASELINE_M, 0.0))


def test_disparity_message_fields_and_principal_point_correction():
    disp = np.full((4, 6), 20.0, np.float32)
    header = Header(frame_id="left_optical")
    header.stamp.sec, header.stamp.nanosec = 12, 34
    msg = disparity_message(disp, header, StereoGeometry(F_PX, BASELINE_M, -10.0), 160.0)
    assert (msg.f, msg.t, msg.delta_d) == pytest.approx((F_PX, BASELINE_M, DELTA_D))
    assert (msg.min_disparity, msg.max_disparity) == pytest.approx((10.0, 170.0))
    window = msg.valid_window
    assert (window.x_offset, window.y_offset, window.width, window.height) == (0, 0, 6, 4)
    assert msg.header == header and msg.image.header == header
    # d' = d - (cx_l - cx_r), so that Z = f * T / d'
    np.testing.assert_array_equal(np.frombuffer(msg.image.data, np.float32), 30.0)


def test_binning_and_roi_scale_the_projection_as_image_geometry_does():
    from sensor_msgs.msg import RegionOfInterest

    from edgestereo_ros.stereo.camera import projection
    from edgestereo_ros.stereo.reprojection import stereo_camera

    left, right = camera_info(0, CX_LEFT, 0.0), camera_info(0, CX_RIGHT, -F_PX * BASELINE_M)
    assert projection(left) == (F_PX, F_PX, CX_LEFT, 240.0, 0.0, 640, 480)
    for info in (left, right):
        info.binning_x, info.binning_y = 2, 4
        info.roi = RegionOfInterest(x_offset=100, y_offset=40, width=400, height=320)
    binned = projection(right)
    assert binned == pytest.approx(
        (
            F_PX / 2,
            F_PX / 4,
            (CX_RIGHT - 100) / 2,
            (240.0 - 40) / 4,
            -F_PX * BASELINE_M / 2,
            200,
            80,
        )
    )
    # f in binned pixels; the baseline, a length, is unchanged
    geometry = stereo_geometry(left, right)
    assert geometry == pytest.approx(StereoGeometry(F_PX / 2, BASELINE_M, (CX_LEFT - CX_RIGHT) / 2))
    camera = stereo_camera(left, right)
    assert (camera.fx, camera.fy, camera.cx, camera.cy, camera.baseline) == pytest.approx(
        (F_PX / 2, F_PX / 4, (CX_LEFT - 100) / 2, 50.0, BASELINE_M)
    )
    left.binning_x = left.binning_y = 0  # 0 means no binning
    left.roi = RegionOfInterest()
    assert projection(left)[:4] == (F_PX, F_PX, CX_LEFT, 240.0)
