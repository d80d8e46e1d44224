# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Rectification from CameraInfo: raw images synthesised from a rectified one through a known
distortion and rotation (with OpenCV's point undistortion, not the code under test's maps)
come back to the rectified image."""

import argparse

import cv2
import numpy as np
import pytest
from conftest import image_msg, ns_of
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Writer
from sensor_msgs.msg import CameraInfo
from skimage.data import stereo_motorcycle
from test_bag import TYPESTORE, _floats, read_output

from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.camera import ImageError, projection
from edgestereo_ros.stereo.rectification import Rectifier, calibration
from edgestereo_ros.tools import bag

H, W = 500, 741
K = np.array([[600.0, 0.0, 371.0], [0.0, 600.0, 249.0], [0.0, 0.0, 1.0]])
R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
P = np.array([[560.0, 0.0, 372.0, 0.0], [0.0, 560.0, 248.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
MODELS = {
    "plumb_bob": (-0.25, 0.08, 0.001, -0.0005, 0.0),
    "rational_polynomial": (-0.2, 0.05, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0),
    "equidistant": (-0.05, 0.01, 0.0, 0.0),
}


def _info(model: str, d, k=K, r=R, p=P, binning=(0, 0), roi=(0, 0, 0, 0)) -> CameraInfo:
    info = CameraInfo(
        width=W,
        height=H,
        distortion_model=model,
        d=list(d),
        k=k.ravel().tolist(),
        r=r.ravel().tolist(),
        p=p.ravel().tolist(),
        binning_x=binning[0],
        binning_y=binning[1],
    )
    info.roi.x_offset, info.roi.y_offset, info.roi.width, info.roi.height = roi
    return info


def _bin(image: np.ndarray, bx: int, by: int) -> np.ndarray:
    """What a camera binning bx x by pixels sends: each bin's mean."""
    h, w = image.shape[0] // by, image.shape[1] // bx
    return cv2.resize(image[: h * by, : w * bx], (w, h), interpolation=cv2.INTER_AREA)


def _inside(rectify: Rectifier, info: CameraInfo, size: tuple[int, int]) -> np.ndarray:
    """Pixels of the rectified image whose whole bilinear neighbourhood lies
    inside the raw image."""
    covered = rectify(np.full(size[::-1], 255, np.uint8), info, "/l", "/i") == 255
    return cv2.erode(covered.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)


@pytest.fixture(scope="module")
def rectified() -> np.ndarray:
    """A smooth rectified view (double bilinear resampling of fine texture would
    blur the comparison)."""
    return cv2.GaussianBlur(stereo_motorcycle()[0], (0, 0), 2.0)


def _raw_from_rectified(rectified: np.ndarray, model: str, d) -> np.ndarray:
    """raw(u, v) = rectified(undistort(u, v)): each raw pixel looks up where it
    lands after rectification."""
    grid = np.stack(
        np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)), axis=-1
    ).reshape(-1, 1, 2)
    undistort = cv2.fisheye.undistortPoints if model == "equidistant" else cv2.undistortPoints
    d = (
        np.asarray(d, np.float64).reshape(-1, 1)
        if model == "equidistant"
        else np.asarray(d, np.float64)
    )
    landed = undistort(grid, K, d, R=R, P=P).reshape(H, W, 2).astype(np.float32)
    return cv2.remap(
        rectified, landed[..., 0], landed[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )


@pytest.mark.parametrize("model", sorted(MODELS))
def test_raw_images_rectify_back_to_the_rectified_view(rectified, model):
    raw = _raw_from_rectified(rectified, model, MODELS[model])
    rectify = Rectifier()
    back = rectify(raw, _info(model, MODELS[model]), "/left/image_raw", "/left/camera_info")
    covered = (
        rectify(
            np.full((H, W), 255, np.uint8),
            _info(model, MODELS[model]),
            "/left/image_raw",
            "/left/camera_info",
        )
        == 255
    )
    inside = cv2.erode(covered.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    assert inside.mean() > 0.9
    error = np.abs(back.astype(int) - rectified)[inside].mean()
    assert error < 0.75
    # the raw view really differs
    assert np.abs(raw.astype(int) - rectified)[inside].mean() > 8 * error


def test_mono16_and_bgr_views_are_rectified_and_rectified_infos_leave_images_alone(rectified):
    raw = _raw_from_rectified(rectified, "plumb_bob", MODELS["plumb_bob"])
    rectify = Rectifier()
    info = _info("plumb_bob", MODELS["plumb_bob"])
    # a negative-stride view, as BGR messages give
    colour = rectify(raw[..., ::-1], info, "/l", "/i")[..., ::-1]
    np.testing.assert_array_equal(colour, rectify(raw, info, "/l", "/i"))
    mono = cv2.cvtColor(raw, cv2.COLOR_RGB2GRAY)
    deep = rectify(mono.astype(np.uint16) * 257, info, "/l", "/i")
    assert deep.dtype == np.uint16
    np.testing.assert_allclose(deep / 257.0, rectify(mono, info, "/l", "/i"), atol=1.0)
    # image_geometry's rule: no distortion, no remap, whatever R and P say
    for d in ((), (0.0,) * 5):
        assert rectify(raw, _info("plumb_bob", d), "/l", "/i") is raw


@pytest.mark.parametrize(
    "model, d",
    [
        ("rational_polynomial", MODELS["plumb_bob"]),
        ("plumb_bob", MODELS["rational_polynomial"]),
        ("rational_polynomial", MODELS["rational_polynomial"] + (0.0,) * 6),
    ],
)
def test_every_coefficient_count_opencv_takes_rectifies_as_the_same_lens(rectified, model, d):
    raw = _raw_from_rectified(
        rectified, "plumb_bob" if len(d) == 5 else "rational_polynomial", d[:8]
    )
    back = Rectifier()(raw, _info(model, d), "/l", "/i")
    assert np.abs(back.astype(int) - rectified)[100:400, 100:640].mean() < 0.75


@pytest.mark.parametrize(
    "change, words",
    [
        ({"distortion_model": "fisheye_unknown"}, "distortion_model 'fisheye_unknown'"),
        (
            {"d": [0.1, 0.2, 0.3]},
            "plumb_bob takes 0 or 4 or 5 or 8 or 12 or 14 coefficients in D, got 3",
        ),
        (
            {"distortion_model": "equidistant", "d": [0.1] * 5},
            "equidistant takes 0 or 4 coefficients in D, got 5",
        ),
        ({"k": [0.0] * 9}, "rectify needs K, P and the image size"),
        (
            {"roi": (500, 0, 300, 200)},
            "the ROI 300x200\\+500\\+0 does not lie within the 741x500 sensor",
        ),
        ({"roi": (0, 0, 1, 100), "binning": (2, 1)}, "the ROI 1x100 is smaller than one 2x1 bin"),
    ],
)
def test_unusable_camera_info_is_refused_naming_the_topic(change, words):
    framing = {name: change.pop(name) for name in ("roi", "binning") if name in change}
    info = _info("plumb_bob", MODELS["plumb_bob"], **framing)
    for name, value in change.items():
        setattr(info, name, value)
    with pytest.raises(ImageError, match=words) as caught:
        calibration(info, "/stereo/left/camera_info")
    assert "/stereo/left/camera_info" in str(caught.value)


def test_missing_info_and_size_mismatch_are_refused():
    rectify = Rectifier()
    with pytest.raises(
        ImageError, match="rectify needs /left/camera_info, and none has arrived yet"
    ):
        rectify(np.zeros((H, W), np.uint8), None, "/left/image_raw", "/left/camera_info")
    with pytest.raises(
        ImageError, match="/left/image_raw is 640x480 but /left/camera_info describes 741x500"
    ):
        rectify(
            np.zeros((480, 640), np.uint8),
            _info("plumb_bob", MODELS["plumb_bob"]),
            "/left/image_raw",
            "/left/camera_info",
        )


def test_an_roi_camera_rectifies_to_the_window_of_the_whole_sensor(rectified):
    """image_geometry's rule: the ROI's rectified image is that window of the sensor's, pixel for
    pixel, wherever its source lies inside the ROI."""
    raw = _raw_from_rectified(rectified, "plumb_bob", MODELS["plumb_bob"])
    x, y, w, h = 120, 64, 480, 360
    info = _info("plumb_bob", MODELS["plumb_bob"], roi=(x, y, w, h))
    rectify = Rectifier()
    window = rectify(np.ascontiguousarray(raw[y : y + h, x : x + w]), info, "/l", "/i")
    whole = Rectifier()(raw, _info("plumb_bob", MODELS["plumb_bob"]), "/l", "/i")[
        y : y + h, x : x + w
    ]
    inside = _inside(rectify, info, (w, h))
    assert window.shape == whole.shape == (h, w, 3) and inside.mean() > 0.8
    np.testing.assert_array_equal(window[inside], whole[inside])
    # the sources outside the ROI are black, not guessed
    assert (window[~inside] < whole[~inside]).any()
    assert projection(info)[5:] == calibration(info, "/i").image_size == (w, h)


@pytest.mark.parametrize(
    "binning, roi", [((2, 2), (0, 0, 0, 0)), ((2, 1), (0, 0, 0, 0)), ((2, 2), (100, 50, 500, 400))]
)
def test_a_binned_camera_rectifies_to_the_binned_rectified_view(rectified, binning, roi):
    raw = _raw_from_rectified(rectified, "plumb_bob", MODELS["plumb_bob"])
    x, y, w, h = roi if any(roi) else (0, 0, W, H)
    info = _info("plumb_bob", MODELS["plumb_bob"], binning=binning, roi=roi)
    sent = _bin(raw[y : y + h, x : x + w], *binning)
    rectify = Rectifier()
    back = rectify(sent, info, "/l", "/i")
    expected = _bin(rectified[y : y + h, x : x + w], *binning)
    inside = _inside(rectify, info, sent.shape[1::-1])
    assert back.shape == expected.shape and inside.mean() > 0.8
    error = np.abs(back.astype(int) - expected)[inside].mean()
    # 0.85-1.1 grey levels: two resamplings of a view with half the full-size blur
    assert error < 1.5
    assert np.abs(sent.astype(int) - expected)[inside].mean() > 20 * error
    with pytest.raises(
        ImageError,
        match=rf"/l is {w}x{h} but /i describes {w // binning[0]}x{h // binning[1]} \((ROI "
        rf"{w}x{h}\+{x}\+{y}, )?binning|/l is {w}x{h} but /i describes "
        rf"{w // binning[0]}x{h // binning[1]} \({W}x{H} binned",
    ):
        rectify(np.ascontiguousarray(raw[y : y + h, x : x + w]), info, "/l", "/i")


def _pair_infos(model: str = "plumb_bob", **framing):
    """Left and right raw-camera infos of one pair: the right P carries -f * baseline."""
    right_p = P.copy()
    right_p[0, 3] = -P[0, 0] * 0.12
    return _info(model, MODELS[model], **framing), _info(model, MODELS[model], p=right_p, **framing)


@pytest.mark.parametrize(
    "framing",
    [{}, {"binning": (2, 2), "roi": (100, 50, 512, 384)}],
    ids=["whole sensor", "binned ROI"],
)
def test_node_rectifies_raw_images_before_matching(make_rig, tiny_weights, rectified, framing):
    rig = make_rig(rectify=True)
    raw = _raw_from_rectified(rectified, "plumb_bob", MODELS["plumb_bob"])
    if framing:
        x, y, w, h = framing["roi"]
        raw = _bin(raw[y : y + h, x : x + w], *framing["binning"])
    shifted = np.ascontiguousarray(np.roll(raw, -6, axis=1))
    rig.send_pair(1_000_000_000, raw, shifted)  # before any camera_info: refused, not guessed
    status, _ = rig.wait_status(lambda v: v.get("rejected inputs") == "1")
    assert (
        "/right/image_raw: rectify needs /right/camera_info" in status.message
        or "/left/image_raw: rectify needs /left/camera_info" in status.message
    )
    left_info, right_info = _pair_infos(**framing)
    rig.pub_left_info.publish(left_info)
    rig.pub_right_info.publish(right_info)
    assert rig.wait_for(lambda: rig.node._infos[1] is not None and rig.node._infos[0] is not None)
    rig.send_pair(2_000_000_000, raw, shifted)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 1)
    msg = rig.messages("disparity")[0]
    assert ns_of(msg.header.stamp) == 2_000_000_000 and msg.t == pytest.approx(0.12)
    assert msg.f == pytest.approx(P[0, 0] / framing.get("binning", (1, 1))[0])
    rectify_left, rectify_right = Rectifier(), Rectifier()
    expected, _ = StereoPredictor.from_pretrained(tiny_weights, num_threads=1).predict(
        rectify_left(raw, left_info, "l", "li"), rectify_right(shifted, right_info, "r", "ri")
    )
    np.testing.assert_allclose(
        np.frombuffer(bytes(msg.image.data), np.float32).reshape(raw.shape[:2]), expected, atol=1e-4
    )
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert float(values["rectify ms mean"]) > 0


def test_bag_rectifies_raw_topics(tmp_path, tiny_weights, rectified, capsys):
    raw = _raw_from_rectified(rectified, "equidistant", MODELS["equidistant"])
    shifted = np.ascontiguousarray(np.roll(raw, -6, axis=1))
    infos = _pair_infos("equidistant")
    source = tmp_path / "in"
    with Writer(source, version=9) as writer:
        for side, info, pixels in (("left", infos[0], raw), ("right", infos[1], shifted)):
            info_topic = writer.add_connection(
                f"/cam/{side}/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TYPESTORE
            )
            writer.write(info_topic, 1, serialize_message(info))
            image_topic = writer.add_connection(
                f"/cam/{side}/image_raw", "sensor_msgs/msg/Image", typestore=TYPESTORE
            )
            writer.write(image_topic, 5, serialize_message(image_msg(pixels, "rgb8", 4)))
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    options = [
        str(source),
        str(tmp_path / "out"),
        "--left",
        "/cam/left/image_raw",
        "--right",
        "/cam/right/image_raw",
        "--weights",
        str(tiny_weights),
        "--threads",
        "1",
        "--quiet",
        "--rectify",
    ]
    assert bag.run(parser.parse_args(options)) == 1
    assert "--rectify needs --left-info and --right-info" in capsys.readouterr().err
    options += ["--left-info", "/cam/left/camera_info", "--right-info", "/cam/right/camera_info"]
    assert bag.run(parser.parse_args(options)) == 0
    ((_, msg),) = read_output(tmp_path / "out")[
        ("/cam/disparity", "stereo_msgs/msg/DisparityImage")
    ]
    expected, _ = StereoPredictor.from_pretrained(tiny_weights, num_threads=1).predict(
        Rectifier()(raw, infos[0], "l", "li"), Rectifier()(shifted, infos[1], "r", "ri")
    )
    np.testing.assert_allclose(_floats(msg.image), expected, atol=1e-4)
