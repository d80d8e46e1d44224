# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""EdgeStereoNode over loopback DDS: outputs, sync, bad input, backpressure,
parameters, QoS, shutdown."""

import signal
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest
import yaml
from conftest import (
    BASELINE_M,
    CX_LEFT,
    CX_RIGHT,
    F_PX,
    REPO,
    TIMEOUT_S,
    OutputReader,
    Rig,
    camera_info,
    image_msg,
    ns_of,
    python_env,
    random_pair,
    spread5,
    stamp_of,
)
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, PointCloud2
from skimage.data import stereo_motorcycle
from stereo_msgs.msg import DisparityImage

from edgestereo_ros.model import StereoPredictor, WeightsError
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.ros.node import PARAMETERS, EdgeStereoNode
from edgestereo_ros.stereo import workers as workers_module
from edgestereo_ros.stereo.workers import MAX_AUTO_WORKERS, default_threads, default_workers

KEYS = [
    "input rate Hz",
    "output rate Hz",
    "inference ms mean",
    "inference ms p95",
    "latency ms p95",
    "dropped pairs",
    "unmatched frames",
    "rejected inputs",
    "model",
    "inference size",
    "threads",
    "inference workers",
]
S = 1_000_000_000


def _count(rig, topic: str, n: int) -> bool:
    return rig.wait_for(lambda: len(rig.messages(topic)) >= n)


def test_pair_in_outputs_out(make_rig):
    rig = make_rig()
    rig.send_info()
    assert rig.wait_for(lambda: rig.node._infos[1] is not None)
    left, right = random_pair()
    stamp = 1_700_000_000 * S + 123_456_789
    rig.send_pair(stamp, left, right)
    assert (
        _count(rig, "disparity", 1) and _count(rig, "disparity_image", 1) and _count(rig, "edge", 1)
    )

    disparity, image, edge = (rig.messages(t)[0] for t in ("disparity", "disparity_image", "edge"))
    for msg in (disparity, disparity.image, image, edge):
        assert ns_of(msg.header.stamp) == stamp and msg.header.frame_id == "left_optical"
    for msg in (disparity.image, image, edge):
        assert (msg.encoding, msg.height, msg.width, msg.step) == ("32FC1", 480, 640, 640 * 4)
    assert disparity.f == pytest.approx(F_PX) and disparity.t == pytest.approx(BASELINE_M)
    offset = CX_LEFT - CX_RIGHT
    assert disparity.min_disparity == pytest.approx(-offset)
    assert disparity.max_disparity == pytest.approx(4 * 40 / 0.5 - offset, rel=1e-5)
    assert disparity.delta_d > 0
    window = disparity.valid_window
    assert (window.x_offset, window.y_offset, window.width, window.height) == (0, 0, 640, 480)
    assert bytes(image.data) == bytes(disparity.image.data)
    edge_values = np.frombuffer(edge.data, np.float32)
    assert edge_values.min() >= 0.0 and edge_values.max() <= 1.0
    assert np.isfinite(np.frombuffer(image.data, np.float32)).all()

    status, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert status.name == "edgestereo: edgestereo" and status.hardware_id
    assert status.level == DiagnosticStatus.OK, status.message
    assert list(values)[: len(KEYS)] == KEYS
    assert (
        values["threads"],
        values["inference size"],
        values["left frames"],
        values["right frames"],
    ) == ("1", "320x240", "1", "1")
    assert values["model"].startswith("lite") and float(values["inference ms mean"]) > 0


def test_trace_and_eager_backends_publish_the_same_disparity(make_rig):
    left, right = random_pair()
    maps = []
    for backend in ("trace", "eager"):
        rig = make_rig(weights=DEFAULT_WEIGHTS, backend=backend)
        rig.send_pair(1_700_000_000 * S, left, right)
        assert _count(rig, "disparity_image", 1)
        msg = rig.messages("disparity_image")[0]
        maps.append(np.frombuffer(msg.data, np.float32).reshape(msg.height, msg.width))
        rig.close()
    assert maps[0].std() > 0
    np.testing.assert_allclose(maps[0], maps[1], atol=1e-3)


def test_without_camera_info_f_and_t_are_zero_and_diagnostics_warn(make_rig):
    rig = make_rig()
    rig.send_pair(5 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)
    assert (rig.messages("disparity")[0].f, rig.messages("disparity")[0].t) == (0.0, 0.0)
    status, _ = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert status.level == DiagnosticStatus.WARN and "right/camera_info" in status.message


def test_swapped_camera_infos_are_pointed_out(make_rig):
    rig = make_rig()
    # the right camera's info on the left topic
    rig.pub_left_info.publish(camera_info(0, CX_RIGHT, -F_PX * BASELINE_M))
    rig.pub_right_info.publish(camera_info(0, CX_LEFT, 0.0))
    assert rig.wait_for(lambda: rig.node._infos[1] is not None)
    rig.send_pair(5 * S, *random_pair())
    assert _count(rig, "disparity", 1)
    status, _ = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert status.level == DiagnosticStatus.WARN
    assert (
        "/right/camera_info has P[3] = 0, but a right camera's is -fx * baseline < 0: are left "
        "and right swapped?" in status.message
    )


def test_binned_camera_info_matches_binned_images_and_a_full_size_one_warns(make_rig):
    rig = make_rig()
    # for 640x480
    infos = [camera_info(0, CX_LEFT, 0.0), camera_info(0, CX_RIGHT, -F_PX * BASELINE_M)]
    for info in infos:
        info.binning_x = info.binning_y = 4
    rig.pub_left_info.publish(infos[0])
    rig.pub_right_info.publish(infos[1])
    assert rig.wait_for(lambda: None not in rig.node._infos)
    rig.send_pair(5 * S, *random_pair(120, 160))
    assert _count(rig, "disparity", 1)
    disparity = rig.messages("disparity")[0]
    assert (disparity.f, disparity.t) == (pytest.approx(F_PX / 4), pytest.approx(BASELINE_M))
    assert disparity.min_disparity == pytest.approx(-(CX_LEFT - CX_RIGHT) / 4)
    status, _ = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert status.level == DiagnosticStatus.OK, status.message
    rig.send_info()  # unbinned 640x480 infos for the same 160x120 images
    assert rig.wait_for(lambda: rig.node._infos[1].binning_x == 0)
    status, _ = rig.wait_status(lambda v: True)
    assert (
        status.level == DiagnosticStatus.WARN
        and "is for 640x480 images" in status.message
        and "160x120" in status.message
    )


def test_approximate_sync_pairs_jittered_stamps(make_rig):
    rig = make_rig(approximate_sync=True, approximate_sync_tolerance_seconds=0.005)
    left, right = random_pair(96, 128)
    stamps = [10 * S + i * S // 30 for i in range(4)]
    for i, (stamp, jitter_ms) in enumerate(zip(stamps, (3, -2, 4, -1))):
        rig.send_pair(stamp, left, right, right_stamp_ns=stamp + jitter_ms * 1_000_000)
        assert _count(rig, "disparity", i + 1)
    assert [ns_of(m.header.stamp) for m in rig.messages("disparity")] == stamps
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "4")
    assert values["unmatched frames"] == "0"


def test_unmatched_frames_are_counted_and_a_good_pair_still_goes_through(make_rig):
    rig = make_rig(queue_size=2)
    left, right = random_pair(96, 128)
    for i in range(3):  # exact sync; the right stamps are 1 ms off
        rig.send_pair(
            20 * S + i * S // 10, left, right, right_stamp_ns=20 * S + i * S // 10 + 1_000_000
        )
        # the subscription depth is 2 too
        assert rig.wait_for(lambda: rig.node.stats.snapshot(0, 0)[:2] == (i + 1, i + 1))
    status, values = rig.wait_status(
        lambda v: v.get("left frames") == "3" and v.get("right frames") == "3"
    )
    # queues of 2 per side
    assert values["pairs matched"] == "0" and values["unmatched frames"] == "2"
    rig.send_pair(21 * S, left, right)
    assert (
        _count(rig, "disparity", 1) and ns_of(rig.messages("disparity")[0].header.stamp) == 21 * S
    )
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert values["unmatched frames"] == "6"  # the 4 waiting frames aged out by the match
    assert any(
        a.status[0].level == DiagnosticStatus.WARN and "no partner" in a.status[0].message
        for a in rig.messages("diagnostics")
    )


def _mutate(msg: Image, **fields) -> Image:
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


BAD_INPUTS = {
    "unsupported encoding": (
        lambda l, s: _mutate(image_msg(l, "rgb8", s), encoding="yuv422"),  # noqa: E741
        "yuv422",
    ),
    "size mismatch": (None, "a stereo pair has one size"),
    "data length": (
        lambda l, s: _mutate(image_msg(l, "rgb8", s), data=bytes(100)),  # noqa: E741
        "expected step x height",
    ),
    "step too small": (
        lambda l, s: _mutate(image_msg(l[:, :-1], "rgb8", s), width=l.shape[1]),  # noqa: E741
        "smaller than width x bytes per pixel",
    ),
    "zero size": (
        lambda l, s: _mutate(  # noqa: E741
            image_msg(l, "rgb8", s), height=0, width=0, step=0, data=b""
        ),
        "empty image",
    ),
    "too large": (
        lambda l, s: image_msg(np.zeros((200, 200, 3), np.uint8), "rgb8", s),  # noqa: E741
        "exceeds max_image_pixels",
    ),
}


@pytest.mark.parametrize("kind", sorted(BAD_INPUTS))
def test_bad_input_is_rejected_counted_and_the_next_pair_processed(make_rig, kind):
    rig = make_rig(max_image_pixels=128 * 96)
    left, right = random_pair(96, 128)
    make_bad, reason = BAD_INPUTS[kind]
    bad_left = image_msg(left[:48, :64], "rgb8", S) if make_bad is None else make_bad(left, S)
    rig.send_pair(S, bad_left, image_msg(right, "rgb8", S))
    status, values = rig.wait_status(lambda v: v.get("rejected inputs") == "1")
    assert status.level == DiagnosticStatus.ERROR  # nothing was published since the previous report
    assert reason in status.message and "/left/image_rect" in status.message
    rig.send_pair(2 * S, left, right)
    assert _count(rig, "disparity", 1)
    assert [ns_of(m.header.stamp) for m in rig.messages("disparity")] == [2 * S]
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert values["rejected inputs"] == "1"


@pytest.mark.parametrize(
    "encoding, pad, bigendian",
    [("bgr8", 7, False), ("mono16", 4, True), ("bgra8", 0, False), ("bayer_rggb8", 2, False)],
)
def test_other_encodings_and_layouts_over_dds(make_rig, encoding, pad, bigendian):
    rig = make_rig()
    left, right = random_pair(64, 96)
    if encoding == "mono16":
        left, right = (x[..., 0].astype(np.uint16) * 257 for x in (left, right))
    elif encoding == "bgra8":
        left, right = (
            np.concatenate([x, np.zeros_like(x[..., :1])], axis=2) for x in (left, right)
        )
    elif encoding == "bayer_rggb8":
        left, right = (x[..., 1] for x in (left, right))  # any one-sample-per-pixel mosaic
    rig.send_pair(
        3 * S, *(image_msg(x, encoding, 3 * S, pad=pad, bigendian=bigendian) for x in (left, right))
    )
    assert _count(rig, "disparity", 1)
    assert (
        rig.messages("disparity")[0].image.width,
        rig.messages("disparity")[0].image.height,
    ) == (96, 64)


def test_a_burst_faster_than_the_model_keeps_only_the_newest_pair(make_rig, lite_weights):
    rig = make_rig(
        weights=lite_weights,
        qos=QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
        queue_size=50,
    )
    left, right = random_pair()
    stamps = [30 * S + i * S // 30 for i in range(20)]
    for stamp in stamps:
        rig.send_pair(stamp, left, right)
        assert rig.node.sync.pending <= 2 * rig.node.sync.queue_size
    assert rig.wait_for(
        lambda: any(ns_of(m.header.stamp) == stamps[-1] for m in rig.messages("disparity"))
    )
    published = [ns_of(m.header.stamp) for m in rig.messages("disparity")]
    assert len(published) < len(stamps) and published == sorted(published)
    _, values = rig.wait_status(
        lambda v: v.get("pairs matched") == "20" and v.get("pairs published") == str(len(published))
    )
    assert int(values["dropped pairs"]) == 20 - len(published) > 0


def test_use_sim_time_latency_follows_the_simulated_clock(make_rig):
    rig = make_rig(use_sim_time=True)
    sim_now = 1000 * S
    clock = rig.peer.create_publisher(Clock, "/clock", 10)
    rig.peer.create_timer(0.05, lambda: clock.publish(Clock(clock=stamp_of(sim_now))))
    assert rig.wait_for(lambda: rig.node.get_clock().now().nanoseconds == sim_now)
    rig.send_pair(sim_now - S // 2, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)
    assert ns_of(rig.messages("disparity")[0].header.stamp) == sim_now - S // 2
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    # the simulated clock stands still
    assert float(values["latency ms p95"]) == pytest.approx(500.0, abs=0.5)


def test_invalid_parameters_are_refused_with_name_and_range(make_rig, context):
    rig = make_rig()
    refused = {
        "inference_scale": (0.05, ["inference_scale", "0.1", "1.0"]),
        "max_image_pixels": (0, ["max_image_pixels", "Min: 1"]),
        "approximate_sync_tolerance_seconds": (
            -1.0,
            ["approximate_sync_tolerance_seconds", "Min: 0.0"],
        ),
        "min_confidence": (1.5, ["min_confidence", "Max: 1.0"]),
        "sgbm_num_disparities": (40, ["sgbm_num_disparities", "multiple of 16", "40"]),
    }
    for name, (value, words) in refused.items():
        result = rig.node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        for word in words:
            assert word in result.reason
    assert not rig.node.set_parameters([Parameter("weights", value="other.safetensors")])[
        0
    ].successful

    client = AsyncParameterClient(rig.peer, "edgestereo")
    assert client.wait_for_services(timeout_sec=TIMEOUT_S)
    future = client.set_parameters(
        [Parameter("publish_edge", value=False), Parameter("inference_scale", value=0.5)]
    )
    assert rig.wait_for(future.done) and all(r.successful for r in future.result().results)
    rig.send_pair(4 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)
    assert rig.messages("edge") == []
    assert rig.messages("disparity")[0].max_disparity == pytest.approx(4 * 40 / 0.5)


def test_invalid_startup_values_name_the_parameter(context, tiny_weights):
    refused = {
        "input_qos": (
            "fast",
            "input_qos must be one of auto, sensor_data, reliable, system_default",
        ),
        "backend": ("compile", "backend must be one of trace, eager, got 'compile'"),
        "min_confidence": (-0.5, "min_confidence out of range"),
        "num_threads": (-1, "num_threads out of range"),
        "inference_workers": (-1, "inference_workers out of range"),
    }
    for name, (value, message) in refused.items():
        with pytest.raises(InvalidParameterValueException, match=message):
            EdgeStereoNode(
                context=context,
                parameter_overrides=[
                    Parameter("weights", value=str(tiny_weights)),
                    Parameter(name, value=value),
                ],
            )


@pytest.mark.parametrize(
    "cores, workers, threads",
    [(1, 1, 1), (2, 2, 1), (4, 4, 1), (8, MAX_AUTO_WORKERS, 2), (16, MAX_AUTO_WORKERS, 4)],
)
def test_auto_workers_and_threads_share_the_usable_cores(monkeypatch, cores, workers, threads):
    monkeypatch.setattr(workers_module.os, "sched_getaffinity", lambda pid: set(range(cores)))
    assert (default_workers(), default_threads(default_workers())) == (workers, threads)
    # a single worker leaves a core to DDS and the executor
    assert default_threads(1) == max(1, cores - 1)


def test_a_thread_names_itself_for_the_kernel():
    names = []

    def named() -> None:
        workers_module.name_os_thread("edgestereo-inference-12")  # cut to the kernel's 15 bytes
        with open(f"/proc/self/task/{threading.get_native_id()}/comm") as comm:
            names.append(comm.read().strip())

    thread = threading.Thread(target=named)
    thread.start()
    thread.join()
    assert names == ["edgestereo-infe"]


def test_inference_workers_run_pairs_side_by_side_and_publish_in_stamp_order(
    make_rig, lite_weights
):
    rig = make_rig(
        weights=lite_weights,
        inference_workers=2,
        qos=QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
        queue_size=50,
    )
    _, values = rig.wait_status(lambda v: "inference workers" in v)
    assert (values["inference workers"], values["threads"]) == ("2", "1")
    predict, spans, lock = rig.node.predictor.predict, [], threading.Lock()

    def recorded(left, right):
        start = time.monotonic()
        result = predict(left, right)
        with lock:
            spans.append((threading.current_thread().name, start, time.monotonic()))
        return result

    rig.node.predictor.predict = recorded
    left, right = random_pair()
    stamps = [40 * S + i * S // 30 for i in range(12)]
    for stamp in stamps:
        rig.send_pair(stamp, left, right)
        time.sleep(0.05)
    assert rig.wait_for(
        lambda: any(ns_of(m.header.stamp) == stamps[-1] for m in rig.messages("disparity"))
    )
    published = [ns_of(m.header.stamp) for m in rig.messages("disparity")]
    assert published == sorted(set(published)) and len(published) >= 2
    assert len({name for name, _, _ in spans}) == 2  # both workers ran pairs
    # ... and at the same time
    assert any(a[0] != b[0] and a[1] < b[2] and b[1] < a[2] for a in spans for b in spans)


def test_a_pair_that_finishes_first_waits_for_the_earlier_one(make_rig):
    rig = make_rig(inference_workers=2)
    predict, calls = rig.node.predictor.predict, []

    def first_is_slow(left, right):
        calls.append(threading.current_thread().name)
        if len(calls) == 1:
            time.sleep(1.0)  # the earlier pair is still in the network when the later one is done
        return predict(left, right)

    rig.node.predictor.predict = first_is_slow
    left, right = random_pair()
    rig.send_pair(50 * S, left, right)
    assert rig.wait_for(lambda: len(calls) == 1)
    rig.send_pair(51 * S, left, right)
    assert _count(rig, "disparity", 2)
    assert [ns_of(m.header.stamp) for m in rig.messages("disparity")] == [50 * S, 51 * S]
    assert len(set(calls)) == 2  # the later pair ran on the other worker


def test_missing_or_corrupt_weights_name_the_file(context, tmp_path):
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"not a safetensors file")
    for path in (tmp_path / "missing.safetensors", corrupt):
        with pytest.raises(WeightsError, match=str(path)):
            EdgeStereoNode(
                context=context, parameter_overrides=[Parameter("weights", value=str(path))]
            )


def test_auto_qos_follows_the_publishers(make_rig):
    rig = make_rig(input_qos="auto")
    assert rig.wait_for(lambda: rig.node.input_qos_of("left/image_rect") == "reliable/volatile")
    best_effort = rig.peer.create_publisher(
        Image, "left/image_rect", QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    )
    assert rig.wait_for(lambda: rig.node.input_qos_of("left/image_rect") == "best_effort/volatile")
    assert rig.node.input_qos_of("right/image_rect") == "reliable/volatile"
    rig.peer.destroy_publisher(best_effort)
    assert rig.wait_for(lambda: rig.node.input_qos_of("left/image_rect") == "reliable/volatile")
    assert rig.wait_for(lambda: rig.pub_left.get_subscription_count() == 1)
    rig.send_pair(6 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)


def test_namespace_and_node_name_remap(context, tiny_weights):
    node = EdgeStereoNode(
        context=context,
        namespace="/robot/stereo",
        cli_args=["--ros-args", "-r", "__node:=front_stereo"],
        parameter_overrides=[
            Parameter("weights", value=str(tiny_weights)),
            Parameter("input_qos", value="reliable"),
        ],
    )
    assert node.pub_disparity.topic_name == "/robot/stereo/disparity"
    rig = Rig(context, node, namespace="/robot/stereo")
    try:
        rig.send_pair(7 * S, *random_pair(96, 128))
        assert _count(rig, "disparity", 1)
        status, _ = rig.wait_status(lambda v: v.get("pairs published") == "1")
        assert status.name == "edgestereo: front_stereo"
    finally:
        rig.close()


def _start(weights) -> OutputReader:
    command = [
        sys.executable,
        "-m",
        "edgestereo_ros.ros.node",
        "--ros-args",
        "-p",
        f"weights:={weights}",
        "-p",
        "num_threads:=1",
    ]
    return OutputReader(
        subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=python_env()
        )
    )


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_executable_shuts_down_cleanly_on_signals(tiny_weights, sig):
    node = _start(tiny_weights)
    assert node.wait_for("ready:"), node.text
    node.process.send_signal(sig)
    assert node.finish() == 0, node.text
    assert "Traceback" not in node.text


def test_executable_with_missing_weights_exits_with_one_error_line(tmp_path):
    missing = tmp_path / "none.safetensors"
    node = _start(missing)
    assert node.finish() == 1
    lines = [line for line in node.lines if line.strip()]
    assert len(lines) == 1 and str(missing) in lines[0] and "Traceback" not in node.text, node.text


def test_config_file_holds_the_declared_defaults(context, tiny_weights):
    params = REPO / "config" / "edgestereo.yaml"
    values = yaml.safe_load(params.read_text())["/**"]["ros__parameters"]
    assert values == {name: spec.default for name, spec in PARAMETERS.items()}
    node = EdgeStereoNode(
        context=context,
        cli_args=["--ros-args", "--params-file", str(params), "-p", f"weights:={tiny_weights}"],
    )
    try:
        assert node.get_parameter("queue_size").value == values["queue_size"]
        assert node.get_parameter("input_qos").value == "auto"
    finally:
        node.destroy_node()


def test_demo_replays_the_motorcycle_pair_through_the_node(tmp_path, tiny_weights):
    demo = [
        sys.executable,
        "-m",
        "edgestereo_ros.tools.demo",
        "--out",
        str(tmp_path / "demo"),
        "--repeat",
        "2",
        "--timeout",
        str(TIMEOUT_S),
    ]
    result = subprocess.run(
        [*demo, "--weights", str(tiny_weights)],
        capture_output=True,
        text=True,
        timeout=300,
        env=python_env(OMP_NUM_THREADS="1"),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "latency" in result.stdout
    disparity, edge, view = (
        cv2.imread(str(tmp_path / "demo" / name), cv2.IMREAD_UNCHANGED)
        for name in ("disparity.png", "edge.png", "points.png")
    )
    assert (
        disparity.shape[0] == 500
        and disparity.ndim == 3
        and edge.shape == (500, 741)
        and view.shape == (500, 2 * 741, 3)
    )
    ply = (tmp_path / "demo" / "points.ply").read_bytes()
    header, _, body = ply.partition(b"end_header\n")
    vertices = int(header.split(b"element vertex ")[1].split(b"\n")[0])
    assert 0 < vertices <= 500 * 741 and len(body) == vertices * 15  # x y z float32, r g b uint8
    assert "points in points2" in result.stdout

    missing = tmp_path / "missing.safetensors"
    result = subprocess.run(
        [*demo, "--weights", str(missing)],
        capture_output=True,
        text=True,
        timeout=300,
        env=python_env(),
    )
    assert (
        result.returncode != 0
        and str(missing) in result.stderr
        and "did not start" in result.stderr
    )


def test_outputs_reach_reliable_and_best_effort_readers(make_rig):
    rig = make_rig()
    best_effort = []
    rig.peer.create_subscription(
        DisparityImage,
        "disparity",
        best_effort.append,
        QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    assert rig.wait_for(lambda: rig.node.pub_disparity.get_subscription_count() == 2)
    rig.send_pair(8 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1) and rig.wait_for(lambda: len(best_effort) == 1)


def test_qos_overrides_apply_to_outputs_and_fixed_inputs(context, tiny_weights):
    overrides = {
        "weights": str(tiny_weights),
        "input_qos": "reliable",
        "qos_overrides./disparity.publisher.depth": 1,
        "qos_overrides./left/image_rect.subscription.reliability": "best_effort",
    }
    node = EdgeStereoNode(
        context=context, parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]
    )
    try:
        assert node.pub_disparity.qos_profile.depth == 1
        assert node.input_qos_of("left/image_rect") == "best_effort/volatile"
        assert node.input_qos_of("right/image_rect") == "reliable/volatile"
    finally:
        node.destroy_node()


def _reader(rig, topic: str, msg_type, publisher) -> list:
    received: list = []
    rig.peer.create_subscription(
        msg_type,
        topic,
        received.append,
        QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE),
    )
    assert rig.wait_for(lambda: publisher.get_subscription_count() == 1)
    return received


def _motorcycle_through_the_node(make_rig, **parameters):
    """The real Motorcycle pair (half size) through a node with the shipped weights, points2,
    depth and ``parameters``: depth edges exist to mark. Returns the rig, the pair and the one
    message received on points2, depth and, with publish_confidence, confidence."""
    left, right, _ = stereo_motorcycle()
    left, right = (
        cv2.resize(image, (370, 250), interpolation=cv2.INTER_AREA) for image in (left, right)
    )
    rig = make_rig(weights=DEFAULT_WEIGHTS, publish_points=True, publish_depth=True, **parameters)
    topics = {"points2": (PointCloud2, rig.node.pub_points), "depth": (Image, rig.node.pub_depth)}
    if parameters.get("publish_confidence"):
        topics["confidence"] = (Image, rig.node.pub_confidence)
    readers = {topic: _reader(rig, topic, *reader) for topic, reader in topics.items()}
    rig.send_info(width=370, height=250)
    assert rig.wait_for(lambda: None not in rig.node._infos)
    rig.send_pair(3 * S, left, right)
    assert _count(rig, "disparity", 1) and rig.wait_for(
        lambda: all(len(received) == 1 for received in readers.values())
    )
    return rig, (left, right), {topic: received[0] for topic, received in readers.items()}


def test_points2_reproject_the_published_disparity_with_discontinuities_invalid(make_rig):
    rig, (left, _), received = _motorcycle_through_the_node(make_rig, max_disparity_spread=2.0)
    cloud, disparity, depth = received["points2"], rig.messages("disparity")[0], received["depth"]
    assert depth.header == disparity.header and (depth.encoding, depth.height, depth.width) == (
        "32FC1",
        250,
        370,
    )
    assert cloud.header == disparity.header and (
        cloud.height,
        cloud.width,
        cloud.point_step,
        cloud.is_dense,
    ) == (250, 370, 32, False)
    assert [(f.name, f.offset) for f in cloud.fields] == [("x", 0), ("y", 4), ("z", 8), ("rgb", 16)]

    d = np.frombuffer(disparity.image.data, np.float32).reshape(250, 370)
    valid = d >= disparity.min_disparity
    # the spread filter removed the depth edges, and only those
    assert 0.5 < valid.mean() < 0.99, valid.mean()
    values = np.frombuffer(cloud.data, np.float32).reshape(250, 370, 8)
    assert np.isnan(values[~valid][:, :3]).all() and np.isfinite(values[valid][:, :3]).all()
    z = disparity.f * disparity.t / d[valid]
    v, u = np.nonzero(valid)
    np.testing.assert_allclose(values[valid][:, 2], z, rtol=1e-5)
    np.testing.assert_array_equal(
        np.frombuffer(depth.data, np.float32).reshape(250, 370), values[..., 2]
    )
    np.testing.assert_allclose(values[valid][:, 0], (u - CX_LEFT) * z / F_PX, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(values[valid][:, 1], (v - 240.0) * z / F_PX, rtol=1e-4, atol=1e-6)
    bgr = values.view(np.uint8).reshape(250, 370, 32)[..., 16:19]
    np.testing.assert_array_equal(bgr[..., ::-1], left)
    _, report = rig.wait_status(lambda v: v.get("depth/points2 ms mean", "n/a") != "n/a")
    assert float(report["depth/points2 ms mean"]) > 0


def test_sgbm_fusion_publishes_sgbm_where_it_is_confident(make_rig):
    """A random-init network is far off a pair of one disparity; SGBM's confident pixels are not."""
    right, left = random_pair(96, 160, shift=8)  # swapped: the left sees the scene 8 px right

    def published(rig) -> np.ndarray:
        rig.send_pair(S, left, right)
        assert _count(rig, "disparity", 1)
        msg = rig.messages("disparity")[0].image
        return np.frombuffer(msg.data, np.float32).reshape(96, 160)[:, 32:128]

    assert np.mean(np.abs(published(make_rig()) - 8.0) <= 1.0) < 0.5
    rig = make_rig(sgbm_fusion=True, sgbm_num_disparities=32)
    assert np.mean(np.abs(published(rig) - 8.0) <= 1.0) > 0.9
    _, report = rig.wait_status(lambda v: v.get("sgbm_fusion ms mean", "n/a") != "n/a")
    assert float(report["sgbm_fusion ms mean"]) > 0


def test_an_opencv_failure_in_a_pair_is_counted_and_the_next_pair_processed(make_rig, monkeypatch):
    from edgestereo_ros.stereo import pipeline

    fuse = pipeline.fuse_with_sgbm
    calls = []

    def failing_once(*args):
        calls.append(1)
        if len(calls) == 1:
            raise cv2.error("an OpenCV failure")
        return fuse(*args)

    monkeypatch.setattr(pipeline, "fuse_with_sgbm", failing_once)
    rig = make_rig(sgbm_fusion=True)
    rig.send_pair(S, *random_pair(96, 160))
    status, _ = rig.wait_status(lambda v: v.get("rejected inputs") == "1")
    assert "inference failed" in status.message and "an OpenCV failure" in status.message
    rig.send_pair(2 * S, *random_pair(96, 160))
    assert _count(rig, "disparity", 1)
    assert [ns_of(m.header.stamp) for m in rig.messages("disparity")] == [2 * S]


def _floats(msg: Image) -> np.ndarray:
    assert (msg.encoding, msg.step) == ("32FC1", msg.width * 4)
    return np.frombuffer(msg.data, np.float32).reshape(msg.height, msg.width)


def test_min_confidence_invalidates_pixels_beside_max_disparity_spread(make_rig):
    """The shipped weights' confidence varies over Motorcycle: there are pixels to mark."""
    rig, pair, received = _motorcycle_through_the_node(
        make_rig, publish_confidence=True, max_disparity_spread=2.0, min_confidence=0.5
    )
    disparity = rig.messages("disparity")[0]
    assert received["confidence"].header == disparity.header
    conf = _floats(received["confidence"])
    assert conf.shape == (250, 370) and conf.min() >= 0.0 and conf.max() <= 1.0
    raw, _, expected = StereoPredictor.from_pretrained(
        DEFAULT_WEIGHTS, num_threads=1, backend="eager"
    ).predict(*pair, confidence=True)
    np.testing.assert_allclose(conf, expected, atol=1e-3)  # the node's graph is traced

    spread = spread5(raw)
    clear = (np.abs(spread - 2.0) > 0.01) & (np.abs(conf - 0.5) > 1e-3)
    marked, low = spread > 2.0, conf < 0.5
    assert marked.any() and (low & ~marked & clear).any()  # min_confidence marks more
    valid = _floats(disparity.image) >= disparity.min_disparity
    np.testing.assert_array_equal(valid[clear], ~(marked | low)[clear])
    xyz = np.frombuffer(received["points2"].data, np.float32).reshape(250, 370, 8)[..., :3]
    assert np.isnan(xyz[~valid]).all() and np.isfinite(xyz[valid]).all()
    np.testing.assert_array_equal(np.isnan(_floats(received["depth"])), ~valid)
    _, report = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert report["confidence source"] == rig.node.predictor.confidence_source


def test_confidence_only_when_enabled_and_subscribed(make_rig):
    rig = make_rig()
    _, report = rig.wait_status(lambda v: "confidence source" in v)
    assert report["confidence source"] == "off (publish_confidence false, min_confidence 0)"
    confidences = _reader(rig, "confidence", Image, rig.node.pub_confidence)
    rig.send_pair(4 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)
    rig.node.set_parameters([Parameter("publish_confidence", value=True)])
    rig.send_pair(5 * S, *random_pair(96, 128, seed=1))
    assert _count(rig, "disparity", 2) and rig.wait_for(lambda: len(confidences) == 1)
    msg = confidences[0]
    # none for the pair before the switch; the left image's header
    assert ns_of(msg.header.stamp) == 5 * S and msg.header.frame_id == "left_optical"
    assert (msg.height, msg.width) == (96, 128)
    values = _floats(msg)
    assert values.min() >= 0.0 and values.max() <= 1.0
    _, report = rig.wait_status(lambda v: v.get("pairs published") == "2")
    assert report["confidence source"] in ("head", "spread")

    def unsubscribe(topics: tuple[str, ...], publishers: tuple) -> None:
        for subscription in list(rig.peer.subscriptions):
            if subscription.topic_name in topics:
                rig.peer.destroy_subscription(subscription)
        assert rig.wait_for(lambda: all(p.get_subscription_count() == 0 for p in publishers))

    node = rig.node
    unsubscribe(
        ("/disparity", "/disparity_image", "/edge"),
        (node.pub_disparity, node.pub_disparity_image, node.pub_edge),
    )
    rig.send_pair(6 * S, *random_pair(96, 128, seed=2))  # a confidence subscriber alone: run
    assert rig.wait_for(lambda: len(confidences) == 2)
    assert ns_of(confidences[1].header.stamp) == 6 * S
    unsubscribe(("/confidence",), (node.pub_confidence,))
    assert not node._selection().confidence  # nobody listens: not built


def test_points2_only_when_enabled_and_camera_info_arrived(make_rig):
    rig = make_rig()
    clouds = _reader(rig, "points2", PointCloud2, rig.node.pub_points)
    depths = _reader(rig, "depth", Image, rig.node.pub_depth)
    rig.send_info(width=128, height=96)
    assert rig.wait_for(lambda: None not in rig.node._infos)
    rig.send_pair(4 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 1)
    rig.node.set_parameters(
        [
            Parameter("publish_points", value=True),
            Parameter("use_color", value=False),
            Parameter("avoid_point_cloud_padding", value=True),
        ]
    )
    rig.send_pair(5 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 2) and rig.wait_for(lambda: len(clouds) == 1)
    assert ns_of(clouds[0].header.stamp) == 5 * S  # none for the pair before the switch
    assert not depths  # publish_depth is still off
    assert [f.name for f in clouds[0].fields] == ["x", "y", "z"] and clouds[0].point_step == 12
    d = np.frombuffer(rig.messages("disparity")[1].image.data, np.float32)
    # max_disparity_spread 0: every pixel valid
    assert (d >= rig.messages("disparity")[1].min_disparity).all()

    rig.node._infos[1] = None  # as before the right camera_info arrives
    rig.send_pair(6 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 3)
    rig.send_info(width=128, height=96)
    assert rig.wait_for(lambda: rig.node._infos[1] is not None)
    rig.send_pair(7 * S, *random_pair(96, 128))
    assert _count(rig, "disparity", 4) and rig.wait_for(lambda: len(clouds) == 2)
    assert ns_of(clouds[1].header.stamp) == 7 * S


def test_no_inference_without_subscribers_and_work_resumes_with_one(make_rig):
    rig = make_rig()
    for subscription in list(rig.peer.subscriptions):
        if subscription.topic_name != "/diagnostics":
            rig.peer.destroy_subscription(subscription)
    outputs = (rig.node.pub_disparity, rig.node.pub_disparity_image, rig.node.pub_edge)
    assert rig.wait_for(lambda: all(p.get_subscription_count() == 0 for p in outputs))
    for i in range(5):
        rig.send_pair(20 * S + i * S // 30, *random_pair(96, 128, seed=i))
    status, values = rig.wait_status(lambda v: v["pairs matched"] == "5")
    assert values["processed pairs"] == "0" and values["idle pairs (no subscribers)"] == "5"
    assert status.message.startswith("idle (no subscribers)")

    received = _reader(rig, "disparity", DisparityImage, rig.node.pub_disparity)
    rig.send_pair(21 * S, *random_pair(96, 128, seed=9))  # the very next pair is run
    assert rig.wait_for(lambda: len(received) == 1)
    assert ns_of(received[0].header.stamp) == 21 * S
    _, values = rig.wait_status(lambda v: v["processed pairs"] == "1")
    assert values["idle pairs (no subscribers)"] == "5"
