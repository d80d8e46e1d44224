# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bag`` round trips on bags the tests write (sqlite3 and mcap), and
the live node agrees."""

import argparse

import numpy as np
import pytest
from conftest import (
    BASELINE_M,
    CX_LEFT,
    CX_RIGHT,
    F_PX,
    camera_info,
    image_msg,
    ns_of,
    random_pair,
    spread5,
    stamp_of,
)
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock

from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.tools import bag

S, MS = 1_000_000_000, 1_000_000
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STAMPS = [50 * S + i * 33 * MS for i in range(3)]
LEFT, RIGHT = "/stereo/left/image_rect", "/stereo/right/image_rect"
LEFT_INFO, RIGHT_INFO = "/stereo/left/camera_info", "/stereo/right/camera_info"
SIZE = (96, 128)
DISPARITY = ("/stereo/disparity", "stereo_msgs/msg/DisparityImage")
DISPARITY_IMAGE, EDGE = (
    ("/stereo/disparity_image", "sensor_msgs/msg/Image"),
    ("/stereo/edge", "sensor_msgs/msg/Image"),
)


def _pair(i: int):
    return random_pair(*SIZE, seed=i)


def write_input_bag(path, storage: str) -> None:
    """Three pairs, camera_info first, and one left frame whose right partner was lost."""
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        topics = {
            t: writer.add_connection(t, m, typestore=TYPESTORE)
            for t, m in (
                (LEFT, "sensor_msgs/msg/Image"),
                (RIGHT, "sensor_msgs/msg/Image"),
                (LEFT_INFO, "sensor_msgs/msg/CameraInfo"),
                (RIGHT_INFO, "sensor_msgs/msg/CameraInfo"),
            )
        }
        writer.write(
            topics[LEFT_INFO],
            STAMPS[0],
            serialize_message(camera_info(STAMPS[0], CX_LEFT, 0.0, SIZE[1], SIZE[0])),
        )
        writer.write(
            topics[RIGHT_INFO],
            STAMPS[0],
            serialize_message(
                camera_info(STAMPS[0], CX_RIGHT, -F_PX * BASELINE_M, SIZE[1], SIZE[0])
            ),
        )
        for i, stamp in enumerate(STAMPS):
            left, right = _pair(i)
            writer.write(
                topics[LEFT],
                stamp + 5 * MS,
                serialize_message(image_msg(left, "rgb8", stamp, "left_optical")),
            )
            right_msg = (
                image_msg(right[..., ::-1], "bgr8", stamp, "right_optical")
                if i == 1
                else image_msg(right, "rgb8", stamp, "right_optical")
            )
            writer.write(topics[RIGHT], stamp + 7 * MS, serialize_message(right_msg))
        lost = STAMPS[-1] + 33 * MS
        writer.write(
            topics[LEFT], lost + 5 * MS, serialize_message(image_msg(_pair(9)[0], "rgb8", lost))
        )


def run_tool(tmp_path, source, weights, *extra) -> tuple[int, object]:
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    output = tmp_path / "out"
    args = parser.parse_args(
        [
            str(source),
            str(output),
            "--left",
            LEFT,
            "--right",
            RIGHT,
            "--left-info",
            LEFT_INFO,
            "--right-info",
            RIGHT_INFO,
            "--weights",
            str(weights),
            "--threads",
            "1",
            "--quiet",
            *extra,
        ]
    )
    return bag.run(args), output


def read_output(path) -> dict:
    """Topic -> list of (log time, message decoded by rosbags, independent of rclpy)."""
    found: dict = {}
    with Reader(path) as reader:
        for connection, log_ns, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            found.setdefault((connection.topic, connection.msgtype), []).append((log_ns, msg))
    return found


def _floats(image) -> np.ndarray:
    assert image.encoding == "32FC1" and image.step == image.width * 4
    return np.frombuffer(image.data.tobytes(), "<f4" if not image.is_bigendian else ">f4").reshape(
        image.height, image.width
    )


@pytest.mark.parametrize("storage, workers", [("sqlite3", 1), ("mcap", 3)])
def test_round_trip(tmp_path, tiny_weights, storage, workers, capsys):
    """With 3 workers the three pairs run side by side and are still written in stamp order."""
    source = tmp_path / "in"
    write_input_bag(source, storage)
    status, output = run_tool(tmp_path, source, tiny_weights, "--workers", str(workers))
    assert status == 0
    assert "3 pairs written" in capsys.readouterr().out
    assert any(p.suffix == (".mcap" if storage == "mcap" else ".db3") for p in output.iterdir())

    found = read_output(output)
    assert set(found) == {DISPARITY, DISPARITY_IMAGE, EDGE}
    disparities = found[DISPARITY]
    assert [ns_of(m.header.stamp) for _, m in disparities] == STAMPS
    # when each pair was complete
    assert [log for log, _ in disparities] == [s + 7 * MS for s in STAMPS]
    predictor = StereoPredictor.from_pretrained(tiny_weights, num_threads=1)
    for i, ((_, msg), (_, image), (_, edge)) in enumerate(
        zip(disparities, found[DISPARITY_IMAGE], found[EDGE])
    ):
        assert (msg.f, msg.t, msg.header.frame_id) == (
            pytest.approx(F_PX),
            pytest.approx(BASELINE_M),
            "left_optical",
        )
        assert (edge.header.stamp.sec, edge.header.stamp.nanosec) == (
            msg.header.stamp.sec,
            msg.header.stamp.nanosec,
        )
        expected, expected_edge = predictor.predict(*_pair(i))
        np.testing.assert_allclose(_floats(msg.image), expected - (CX_LEFT - CX_RIGHT), atol=1e-4)
        np.testing.assert_array_equal(_floats(image), _floats(msg.image))
        np.testing.assert_allclose(_floats(edge), expected_edge, atol=1e-5)


def test_options_namespace_storage_and_no_edge(tmp_path, tiny_weights):
    source = tmp_path / "in"
    write_input_bag(source, "sqlite3")
    status, output = run_tool(
        tmp_path, source, tiny_weights, "--namespace", "/replay", "--storage", "mcap", "--no-edge"
    )
    assert status == 0
    assert {topic for topic, _ in read_output(output)} == {
        "/replay/disparity",
        "/replay/disparity_image",
    }
    assert any(p.suffix == ".mcap" for p in output.iterdir())


def test_points_discontinuities_and_confidence_as_the_node_publishes_them(tmp_path):
    """The shipped weights: random init gives a constant map, with nothing to reproject or mark.
    ``--min-confidence`` marks pixels beside ``--max-disparity-spread``: either rule invalidates."""
    source = tmp_path / "in"
    write_input_bag(source, "sqlite3")
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, num_threads=1)
    expected = [predictor.predict(*_pair(i), confidence=True) for i in range(len(STAMPS))]
    # the spread marks about half the pixels of the first pair, min_confidence about 3 in 4
    threshold = float(np.median(spread5(expected[0][0])))
    min_confidence = float(np.percentile(expected[0][2], 75))
    status, output = run_tool(
        tmp_path,
        source,
        DEFAULT_WEIGHTS,
        "--points",
        "packed",
        "--depth",
        "--max-disparity-spread",
        str(threshold),
        "--confidence",
        "--min-confidence",
        str(min_confidence),
    )
    assert status == 0
    found = read_output(output)
    clouds = found[("/stereo/points2", "sensor_msgs/msg/PointCloud2")]
    assert [ns_of(m.header.stamp) for _, m in clouds] == STAMPS
    depths = found[("/stereo/depth", "sensor_msgs/msg/Image")]
    confidences = found[("/stereo/confidence", "sensor_msgs/msg/Image")]
    for (_, cloud), (_, disparity), (_, depth), (_, confidence), (disp, _, expected_conf) in zip(
        clouds, found[DISPARITY], depths, confidences, expected
    ):
        assert confidence.header == disparity.header
        conf = _floats(confidence)
        assert conf.shape == SIZE and conf.min() >= 0.0 and conf.max() <= 1.0
        np.testing.assert_allclose(conf, expected_conf, atol=1e-3)
        assert (cloud.height, cloud.width, cloud.point_step, cloud.header.frame_id) == (
            *SIZE,
            16,
            "left_optical",
        )
        assert [(f.name, f.offset) for f in cloud.fields] == [
            ("x", 0),
            ("y", 4),
            ("z", 8),
            ("rgb", 12),
        ]
        spread = spread5(disp)
        # the bag's traced graph and this eager run differ by < 1e-3 px
        clear = (np.abs(spread - threshold) > 0.01) & (np.abs(conf - min_confidence) > 1e-3)
        marked, low = spread > threshold, conf < min_confidence
        published = _floats(disparity.image)
        valid = published >= disparity.min_disparity
        assert (marked & clear).any() and (~marked & ~low & clear).any()
        assert (low & ~marked & clear).any()  # min_confidence marks pixels the spread keeps
        np.testing.assert_array_equal(valid[clear], ~(marked | low)[clear])
        np.testing.assert_allclose(published[valid], disp[valid] - (CX_LEFT - CX_RIGHT), atol=1e-3)
        xyz = np.frombuffer(cloud.data.tobytes(), "<f4").reshape(*SIZE, 4)[..., :3]
        assert np.isnan(xyz[~valid]).all() and np.isfinite(xyz[valid]).all()
        np.testing.assert_allclose(
            xyz[valid][:, 2], disparity.f * disparity.t / published[valid], rtol=1e-5
        )
        np.testing.assert_array_equal(_floats(depth), xyz[..., 2])


def test_depth_and_points_need_both_camera_infos(tmp_path, tiny_weights, capsys):
    source = tmp_path / "in"
    write_input_bag(source, "sqlite3")
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    args = parser.parse_args(
        [
            str(source),
            str(tmp_path / "a"),
            "--left",
            LEFT,
            "--right",
            RIGHT,
            "--right-info",
            RIGHT_INFO,
            "--depth",
            "--weights",
            str(tiny_weights),
            "--quiet",
        ]
    )
    assert bag.run(args) == 1
    assert "--depth needs --left-info and --right-info" in capsys.readouterr().err


def test_errors_name_the_topic_or_the_output(tmp_path, tiny_weights, capsys):
    source = tmp_path / "in"
    write_input_bag(source, "sqlite3")
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    args = parser.parse_args(
        [
            str(source),
            str(tmp_path / "a"),
            "--left",
            "/nope",
            "--right",
            RIGHT,
            "--weights",
            str(tiny_weights),
            "--quiet",
        ]
    )
    assert bag.run(args) == 1
    error = capsys.readouterr().err
    assert "--left /nope" in error and LEFT in error
    with pytest.raises(SystemExit):
        parser.parse_args(
            [str(source), str(tmp_path / "b"), "--left", LEFT, "--right", RIGHT]
            + ["--min-confidence", "1.5"]
        )
    assert "--min-confidence: expected a value in [0, 1], got 1.5" in capsys.readouterr().err
    (tmp_path / "out").mkdir()
    assert run_tool(tmp_path, source, tiny_weights)[0] == 1
    assert "already exists" in capsys.readouterr().err


def test_live_node_under_sim_time_gives_the_offline_stamps_and_maps(
    tmp_path, tiny_weights, make_rig
):
    source = tmp_path / "in"
    write_input_bag(source, "sqlite3")
    status, output = run_tool(tmp_path, source, tiny_weights)
    assert status == 0
    offline = read_output(output)[DISPARITY]

    rig = make_rig(use_sim_time=True)
    clock = rig.peer.create_publisher(Clock, "/clock", 10)
    clock.publish(Clock(clock=stamp_of(STAMPS[0])))
    assert rig.wait_for(lambda: rig.node.get_clock().now().nanoseconds == STAMPS[0])
    rig.send_info(STAMPS[0], SIZE[1], SIZE[0])
    assert rig.wait_for(lambda: rig.node._infos[1] is not None)
    for i, stamp in enumerate(STAMPS):  # replay at the recorded log times, one pair at a time
        clock.publish(Clock(clock=stamp_of(stamp + 7 * MS)))
        assert rig.wait_for(lambda: rig.node.get_clock().now().nanoseconds == stamp + 7 * MS)
        rig.send_pair(stamp, *_pair(i))
        assert rig.wait_for(lambda: len(rig.messages("disparity")) == i + 1)
    live = rig.messages("disparity")
    assert [ns_of(m.header.stamp) for m in live] == [ns_of(m.header.stamp) for _, m in offline]
    for msg, (_, reference) in zip(live, offline):
        assert (msg.f, msg.t, msg.min_disparity, msg.max_disparity) == pytest.approx(
            (reference.f, reference.t, reference.min_disparity, reference.max_disparity)
        )
        np.testing.assert_allclose(
            np.frombuffer(msg.image.data, np.float32).reshape(SIZE),
            _floats(reference.image),
            atol=1e-5,
        )
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "3")
    # publish at log time = stamp + 7 ms of sim time
    assert float(values["latency ms p95"]) == pytest.approx(7.0, abs=0.5)
