# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""points2 geometry and layout against OpenCV's reprojection; discontinuity and
low-confidence marking on hand-made maps."""

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, PointField
from std_msgs.msg import Header

from edgestereo_ros.ros.pointcloud import cloud_arrays, point_cloud_message, point_layout
from edgestereo_ros.stereo.invalidation import (
    INVALID_DISPARITY,
    discontinuities,
    invalid_pixels,
    mark_invalid,
)
from edgestereo_ros.stereo.reprojection import (
    StereoCamera,
    depth,
    reproject,
    stereo_camera,
    write_ply,
)
from edgestereo_ros.tools.visualize import render_points

CAMERA = StereoCamera(fx=500.0, fy=500.0, cx=320.5, cy=240.25, baseline=0.12, cx_offset=-10.0)


def _fields(msg) -> dict:
    """Field name -> H x W float32 view, read from the offsets the message itself declares."""
    dtype = np.dtype(
        {
            "names": [f.name for f in msg.fields],
            "formats": ["<f4"] * len(msg.fields),
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_step,
        }
    )
    records = np.frombuffer(bytes(msg.data), dtype=dtype).reshape(msg.height, msg.width)
    return {name: records[name] for name in dtype.names}


def test_reprojection_matches_opencv_reprojectImageTo3D():
    rng = np.random.default_rng(0)
    disp = rng.uniform(1.0, 80.0, (48, 64)).astype(np.float32)
    tx = -CAMERA.baseline  # OpenCV's stereoRectify: Q[3, 2] = -1 / Tx, Q[3, 3] = (cx1 - cx2) / Tx
    q = np.array(
        [
            [1, 0, 0, -CAMERA.cx],
            [0, 1, 0, -CAMERA.cy],
            [0, 0, 0, CAMERA.fx],
            [0, 0, -1 / tx, CAMERA.cx_offset / tx],
        ],
        np.float64,
    )
    expected = cv2.reprojectImageTo3D(disp, q)
    np.testing.assert_allclose(reproject(disp, CAMERA), expected, rtol=1e-5, atol=1e-6)


def test_reprojection_uses_fy_for_y_and_nan_where_invalid_or_at_infinity():
    camera = CAMERA._replace(fy=400.0, cx_offset=5.0)
    disp = np.full((4, 6), 15.0, np.float32)
    disp[0, 0], disp[0, 1] = 5.0, 2.0  # corrected disparity 0 and -3: no finite point in front
    invalid = np.zeros(disp.shape, bool)
    invalid[3, 5] = True
    points = reproject(disp, camera, invalid)
    z = 500.0 * 0.12 / 10.0
    assert points[2, 3, 2] == pytest.approx(z)
    assert points[2, 3, 0] == pytest.approx((3 - camera.cx) * z / 500.0)
    assert points[2, 3, 1] == pytest.approx((2 - camera.cy) * z / 400.0)
    nan = np.isnan(points).all(axis=2)
    assert (
        nan[0, 0] and nan[0, 1] and nan[3, 5] and nan.sum() == 3 and np.isfinite(points[~nan]).all()
    )
    np.testing.assert_array_equal(depth(disp, camera, invalid), points[..., 2])


def _info(p: list[float]) -> CameraInfo:
    msg = CameraInfo(width=640, height=480)
    msg.p = p
    return msg


def test_stereo_camera_from_both_projection_matrices():
    left = _info([500.0, 0, 320.0, 0, 0, 510.0, 240.0, 0, 0, 0, 1, 0])
    right = _info([500.0, 0, 330.0, -60.0, 0, 510.0, 240.0, 0, 0, 0, 1, 0])
    assert stereo_camera(left, right) == StereoCamera(500.0, 510.0, 320.0, 240.0, 0.12, -10.0)
    assert stereo_camera(None, right) is None and stereo_camera(left, None) is None
    # no baseline
    assert (
        stereo_camera(left, _info([500.0, 0, 330.0, 0.0, 0, 510.0, 240.0, 0, 0, 0, 1, 0])) is None
    )
    assert stereo_camera(_info([0.0] * 12), right) is None


@pytest.mark.parametrize(
    "use_color, avoid_padding, step, rgb_offset",
    [
        (True, False, 32, 16),
        (True, True, 16, 12),
        (False, False, 16, None),
        (False, True, 12, None),
    ],
)
def test_layouts_are_stereo_image_procs(use_color, avoid_padding, step, rgb_offset):
    fields, point_step = point_layout(use_color, avoid_padding)
    assert point_step == step
    assert [(f.name, f.offset, f.datatype, f.count) for f in fields[:3]] == [
        (n, 4 * i, PointField.FLOAT32, 1) for i, n in enumerate("xyz")
    ]
    rgb = [(f.name, f.offset, f.datatype) for f in fields[3:]]
    assert rgb == ([("rgb", rgb_offset, PointField.FLOAT32)] if use_color else [])


@pytest.mark.parametrize("avoid_padding", [False, True])
def test_cloud_message_holds_points_and_packed_colour(avoid_padding):
    rng = np.random.default_rng(1)
    points = rng.normal(size=(5, 7, 3)).astype(np.float32)
    points[1, 2] = np.nan
    color = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    header = Header(frame_id="left_optical")
    msg = point_cloud_message(points, color, header, avoid_padding)
    assert (msg.height, msg.width, msg.row_step, msg.is_dense, msg.header.frame_id) == (
        5,
        7,
        msg.point_step * 7,
        False,
        "left_optical",
    )
    assert len(msg.data) == 5 * 7 * msg.point_step
    fields = _fields(msg)
    np.testing.assert_array_equal(np.stack([fields[n] for n in "xyz"], axis=-1), points)
    rgb = fields["rgb"].view(np.uint32)
    np.testing.assert_array_equal(
        np.stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], axis=-1), color
    )
    assert not (rgb >> 24).any()


def test_mono_and_16_bit_images_colour_the_cloud_grey():
    points = np.zeros((2, 3, 3), np.float32)
    mono16 = np.array([[0, 256, 65535], [4096, 512, 1]], np.uint16)
    rgb = _fields(point_cloud_message(points, mono16, Header()))["rgb"].view(np.uint32)
    grey = (mono16 >> 8).astype(np.uint32)
    np.testing.assert_array_equal(rgb, grey << 16 | grey << 8 | grey)
    without = point_cloud_message(points, None, Header())
    assert [f.name for f in without.fields] == ["x", "y", "z"] and without.point_step == 16
    with pytest.raises(ValueError, match="3x2"):
        point_cloud_message(np.zeros((4, 4, 3), np.float32), np.zeros((2, 3), np.uint8), Header())


def test_discontinuities_mark_the_window_around_a_step_only():
    disp = np.full((9, 20), 10.0, np.float32)
    disp[:, 10:] = 30.0  # a 20 px step between columns 9 and 10
    disp[:, :3] += np.arange(3, dtype=np.float32) * 0.4  # a gentle slope stays valid
    marked = discontinuities(disp, 2.0)
    assert marked[:, 8:12].all() and not marked[:, :8].any() and not marked[:, 12:].any()
    assert not discontinuities(disp, 25.0).any()
    published = mark_invalid(disp, marked)
    assert (published[marked] == INVALID_DISPARITY).all() and (
        published[~marked] == disp[~marked]
    ).all()
    with pytest.raises(ValueError, match="max_spread"):
        discontinuities(disp, 0.0)


def test_min_confidence_and_max_disparity_spread_mark_the_union():
    disp = np.full((9, 20), 10.0, np.float32)
    disp[:, 10:] = 30.0  # the step marks columns 8 to 11
    confidence = np.full((9, 20), 0.9, np.float32)
    confidence[:3, :4] = 0.2  # low, far from the step
    confidence[:, 9] = 0.49  # low, on the step
    confidence[4, 15] = 0.5  # at the threshold: kept
    assert invalid_pixels(disp, 0.0) is None and invalid_pixels(disp, 0.0, confidence) is None
    low = invalid_pixels(disp, 0.0, confidence, 0.5)
    expected_low = np.zeros((9, 20), bool)
    expected_low[:3, :4] = expected_low[:, 9] = True
    np.testing.assert_array_equal(low, expected_low)
    both = invalid_pixels(disp, 2.0, confidence, 0.5)
    np.testing.assert_array_equal(both, expected_low | discontinuities(disp, 2.0))
    assert both.sum() == 12 + 9 * 4
    with pytest.raises(ValueError, match="min_confidence 0.5 needs the confidence map"):
        invalid_pixels(disp, 2.0, None, 0.5)


@pytest.mark.parametrize("use_color", [True, False])
def test_cloud_arrays_read_back_what_the_message_holds(use_color):
    rng = np.random.default_rng(2)
    points = rng.normal(size=(3, 4, 3)).astype(np.float32)
    color = rng.integers(0, 256, (3, 4, 3), dtype=np.uint8) if use_color else None
    read_points, read_color = cloud_arrays(
        point_cloud_message(points, color, Header(), avoid_padding=not use_color)
    )
    np.testing.assert_array_equal(read_points, points)
    assert read_color is None if color is None else (read_color == color).all()


def test_ply_holds_the_finite_points_and_their_colours(tmp_path):
    points = np.array(
        [[[0.0, 1.0, 2.0], [np.nan, np.nan, np.nan]], [[3.0, 4.0, 5.0], [-1.0, 0.5, 9.0]]],
        np.float32,
    )
    colors = np.array([[[1, 2, 3], [4, 5, 6]], [[7, 8, 9], [10, 11, 12]]], np.uint8)
    assert write_ply(tmp_path / "c.ply", points, colors) == 3
    header, _, body = (tmp_path / "c.ply").read_bytes().partition(b"end_header\n")
    assert b"format binary_little_endian 1.0\nelement vertex 3\n" in header
    rows = np.frombuffer(
        body,
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")],
    )
    assert (
        rows["z"].tolist() == [2.0, 5.0, 9.0]
        and rows["r"].tolist() == [1, 7, 10]
        and rows["b"].tolist() == [3, 9, 12]
    )


def test_render_points_projects_and_keeps_the_nearest():
    f, size = 100.0, (40, 60)
    # two points on the optical axis's pixel at 2 m and 4 m, one 0.4 m to the right at 2 m
    points = np.array([[[0.0, 0.0, 4.0], [0.0, 0.0, 2.0], [0.4, 0.0, 2.0]]], np.float32)
    colors = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255]]], np.uint8)
    image = render_points(points, colors, f, 0.0, size)
    assert image[20, 30].tolist() == [0, 255, 0]  # the nearer of the two on the axis
    assert image[20, 50].tolist() == [0, 0, 255]  # x = f * 0.4 / 2 + 30
    assert (image.reshape(-1, 3) != image[0, 0]).any(axis=1).sum() == 2
    # seen from the side, about the median depth (2 m)
    turned = render_points(points, colors, f, 90.0, size)
    assert not np.array_equal(turned, image)
