# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""image_transport ``compressed`` input: decoding (jpeg, png, mono, 16 bit), the checks made before
decoding, the node over DDS and ``edgestereo bag`` on CompressedImage topics."""

import argparse
import array
import struct
import zlib

import cv2
import numpy as np
import pytest
from conftest import (
    BASELINE_M,
    CX_LEFT,
    CX_RIGHT,
    F_PX,
    camera_info,
    compressed_msg,
    ns_of,
    random_pair,
)
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Writer
from sensor_msgs.msg import CompressedImage
from skimage.data import stereo_motorcycle
from test_bag import TYPESTORE, _floats, read_output

from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.ros.compressed import compressed_to_array, encoded_size
from edgestereo_ros.stereo.camera import ImageError
from edgestereo_ros.tools import bag

S, MS = 1_000_000_000, 1_000_000
TOPIC = "/stereo/left/image_rect/compressed"


@pytest.fixture(scope="module")
def motorcycle():
    left, right, _ = stereo_motorcycle()
    return left, right


def _with_data(msg: CompressedImage, data: bytes) -> CompressedImage:
    msg.data = array.array("B", data)
    return msg


def test_png_colour_mono_and_16_bit_decode_exactly(motorcycle):
    left = motorcycle[0]
    np.testing.assert_array_equal(
        compressed_to_array(compressed_msg(left, "png", 0), 10**7, TOPIC), left
    )
    mono = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    assert compressed_msg(mono, "png", 0).format == "mono8; png compressed "
    decoded = compressed_to_array(compressed_msg(mono, "png", 0), 10**7, TOPIC)
    assert decoded.shape == mono.shape and decoded.dtype == np.uint8
    np.testing.assert_array_equal(decoded, mono)
    deep = (mono.astype(np.uint16) * 257) ^ 0x00FF
    decoded = compressed_to_array(compressed_msg(deep, "png", 0), 10**7, TOPIC)
    assert decoded.dtype == np.uint16
    np.testing.assert_array_equal(decoded, deep)


def test_jpeg_colour_is_rgb_and_close_to_the_original(motorcycle):
    left = motorcycle[0]
    decoded = compressed_to_array(compressed_msg(left, "jpeg", 0), 10**7, TOPIC)
    assert decoded.shape == left.shape
    error = np.abs(decoded.astype(int) - left)
    assert error.mean() < 4.0
    swapped = np.abs(decoded[..., ::-1].astype(int) - left)
    assert swapped.mean() > 3 * error.mean()  # channel order is RGB, not OpenCV's BGR


def test_rgba_png_loses_alpha_and_the_codec_comes_from_the_data(motorcycle):
    left = motorcycle[0]
    rgba = np.concatenate([left, np.full(left.shape[:2] + (1,), 200, np.uint8)], axis=2)
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    msg = _with_data(CompressedImage(format="rgba8; png compressed bgra8"), data.tobytes())
    np.testing.assert_array_equal(compressed_to_array(msg, 10**7, TOPIC), left)
    ok, data = cv2.imencode(".jpg", left[..., ::-1], [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    # as compressed_image_transport's decoder, imdecode decides
    for legacy in ("jpeg", "jpg", "", "rgb8; png compressed bgr8"):
        assert (
            compressed_to_array(
                _with_data(CompressedImage(format=legacy), data.tobytes()), 10**7, TOPIC
            ).shape
            == left.shape
        )


def test_header_size_of_progressive_jpeg_and_after_a_large_app_segment(motorcycle):
    left = motorcycle[0]
    for params in ([], [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]):
        ok, data = cv2.imencode(".jpg", left, params)
        data = data.tobytes()
        # a 60 kB APP1 (EXIF-sized) after SOI
        app = b"\xff\xe1" + struct.pack(">H", 60_002) + bytes(60_000)
        spliced = data[:2] + app + data[2:]
        assert encoded_size(memoryview(spliced), "jpeg") == (741, 500)
        assert cv2.imdecode(np.frombuffer(spliced, np.uint8), cv2.IMREAD_UNCHANGED).shape == (
            500,
            741,
            3,
        )
    ok, data = cv2.imencode(".png", left)
    assert encoded_size(memoryview(data.tobytes()), "png") == (741, 500)


def _jpeg(pixels: np.ndarray) -> bytes:
    return cv2.imencode(".jpg", pixels)[1].tobytes()


def test_jpeg_header_with_fill_bytes_and_restart_markers_and_a_cut_off_header(motorcycle):
    data = _jpeg(motorcycle[0])
    # fill bytes, then a lone RST0 before the first segment
    padded = data[:2] + b"\xff\xff\xff" + b"\xff\xd0" + data[2:]
    assert encoded_size(memoryview(padded), "jpeg") == (741, 500)
    sof = next(i for i in range(2, len(data)) if data[i] == 0xFF and data[i + 1] in (0xC0, 0xC2))
    with pytest.raises(ValueError, match="no JPEG frame header"):
        encoded_size(memoryview(data[: sof + 6]), "jpeg")


def _huge_jpeg(motorcycle) -> bytes:
    """A real JPEG whose frame header claims 60000 x 60000 pixels."""
    data = bytearray(_jpeg(motorcycle[0][:16, :16]))
    sof = next(i for i in range(2, len(data)) if data[i] == 0xFF and data[i + 1] in (0xC0, 0xC2))
    data[sof + 5 : sof + 9] = struct.pack(">HH", 60_000, 60_000)
    return bytes(data)


def _png_header(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", 13)
        + b"IHDR"
        + ihdr
        + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    )


@pytest.mark.parametrize(
    "fmt, data, kind, words",
    [
        (
            "rgb8; png compressed bgr8",
            _png_header(100_000, 100_000) + bytes(64),
            "too large",
            "100000x100000 = 10000000000 pixels exceeds",
        ),
        (
            "rgb8; jpeg compressed bgr8",
            "huge jpeg",
            "too large",
            "60000x60000 = 3600000000 pixels exceeds",
        ),
        (
            "rgb8; png compressed bgr8",
            _png_header(64, 48) + b"not a zlib stream",
            "decode",
            "cannot decode the png data",
        ),
        ("rgb8; png compressed bgr8", _png_header(64, 48)[:20], "decode", "broken png header"),
        (
            "rgb8; jpeg compressed bgr8",
            b"\xff\xd8\xff\xda\x00\x08" + bytes(40),
            "decode",
            "broken jpeg header",
        ),
        ("rgb8; png compressed bgr8", b"", "empty", "empty CompressedImage"),
        ("16UC1; compressedDepth png", _png_header(64, 48), "format", "compressedDepth"),
        ("rgb8; theora compressed", b"\x00" * 32, "format", "neither jpeg nor png"),
    ],
)
def test_bad_compressed_images_are_refused_naming_the_topic(motorcycle, fmt, data, kind, words):
    data = _huge_jpeg(motorcycle) if data == "huge jpeg" else data
    with pytest.raises(ImageError) as caught:
        compressed_to_array(_with_data(CompressedImage(format=fmt), data), 10**7, TOPIC)
    assert caught.value.kind == kind and words in str(caught.value) and TOPIC in str(caught.value)


def test_node_decodes_png_pairs_as_the_raw_path_and_rejects_garbage(make_rig, tiny_weights):
    rig = make_rig(image_transport="compressed")
    assert rig.node.input_qos_of("left/image_rect/compressed") == "reliable/volatile"
    rig.send_info()
    assert rig.wait_for(lambda: rig.node._infos[1] is not None)
    left, right = random_pair()
    rig.send_pair(1 * S, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 1)
    expected, _ = StereoPredictor.from_pretrained(tiny_weights, num_threads=1).predict(left, right)
    disparity = rig.messages("disparity")[0]
    assert ns_of(disparity.header.stamp) == 1 * S and disparity.header.frame_id == "left_optical"
    assert (disparity.f, disparity.t) == (pytest.approx(F_PX), pytest.approx(BASELINE_M))
    np.testing.assert_allclose(_floats(disparity.image), expected - (CX_LEFT - CX_RIGHT), atol=1e-4)

    garbage = _with_data(compressed_msg(left, "png", 2 * S), _png_header(640, 480) + b"broken")
    rig.send_pair(2 * S, garbage, compressed_msg(right, "png", 2 * S, "right_optical"))
    status, values = rig.wait_status(lambda v: v.get("rejected inputs") == "1")
    assert (
        "cannot decode the png data" in status.message
        and "/left/image_rect/compressed" in status.message
    )
    assert (
        float(values["decode ms mean"]) > 0
        and "left/image_rect/compressed: reliable" in values["input qos"]
    )
    rig.send_pair(
        3 * S,
        compressed_msg(left, "jpeg", 3 * S),
        compressed_msg(right, "jpeg", 3 * S, "right_optical"),
    )
    assert rig.wait_for(lambda: len(rig.messages("disparity")) >= 2)
    assert ns_of(rig.messages("disparity")[1].header.stamp) == 3 * S
    rig.send_pair(
        4 * S,
        compressed_msg(left, "jpeg", 4 * S),
        compressed_msg(right[:240, :320], "jpeg", 4 * S, "right_optical"),
    )
    status, _ = rig.wait_status(lambda v: v.get("rejected inputs") == "2")
    assert (
        "is 640x480 but" in status.message
        and "is 320x240: a stereo pair has one size" in status.message
    )


def test_node_refuses_an_unknown_transport(context, tiny_weights):
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.parameter import Parameter

    from edgestereo_ros.ros.node import EdgeStereoNode

    with pytest.raises(
        InvalidParameterValueException, match="image_transport must be one of raw, compressed"
    ):
        EdgeStereoNode(
            context=context,
            parameter_overrides=[
                Parameter("weights", value=str(tiny_weights)),
                Parameter("image_transport", value="theora"),
            ],
        )


def test_bag_reads_compressed_topics(tmp_path, tiny_weights, capsys):
    source, size = tmp_path / "in", (96, 128)
    left_topic, right_topic = "/cam/left/image_rect/compressed", "/cam/right/image_rect/compressed"
    pairs = [random_pair(*size, seed=i) for i in range(2)]
    with Writer(source, version=9) as writer:
        topics = {
            t: writer.add_connection(t, "sensor_msgs/msg/CompressedImage", typestore=TYPESTORE)
            for t in (left_topic, right_topic)
        }
        for side, cx, tx in (("left", CX_LEFT, 0.0), ("right", CX_RIGHT, -F_PX * BASELINE_M)):
            info = writer.add_connection(
                f"/cam/{side}/camera_info", "sensor_msgs/msg/CameraInfo", typestore=TYPESTORE
            )
            writer.write(info, 1, serialize_message(camera_info(0, cx, tx, size[1], size[0])))
        for i, (left, right) in enumerate(pairs):
            stamp = (10 + i) * S
            writer.write(
                topics[left_topic], stamp, serialize_message(compressed_msg(left, "png", stamp))
            )
            writer.write(
                topics[right_topic],
                stamp + MS,
                serialize_message(compressed_msg(right, "png", stamp, "right_optical")),
            )
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    args = parser.parse_args(
        [
            str(source),
            str(tmp_path / "out"),
            "--left",
            left_topic,
            "--right",
            right_topic,
            "--left-info",
            "/cam/left/camera_info",
            "--right-info",
            "/cam/right/camera_info",
            "--weights",
            str(tiny_weights),
            "--threads",
            "1",
            "--quiet",
        ]
    )
    assert bag.run(args) == 0
    assert "2 pairs written" in capsys.readouterr().out
    found = read_output(tmp_path / "out")
    disparities = found[("/cam/disparity", "stereo_msgs/msg/DisparityImage")]
    predictor = StereoPredictor.from_pretrained(tiny_weights, num_threads=1)
    assert [ns_of(msg.header.stamp) for _, msg in disparities] == [10 * S, 11 * S]
    for (_, msg), (left, right) in zip(disparities, pairs):
        expected, _ = predictor.predict(left, right)
        assert msg.t == pytest.approx(BASELINE_M)
        np.testing.assert_allclose(_floats(msg.image), expected - (CX_LEFT - CX_RIGHT), atol=1e-4)
