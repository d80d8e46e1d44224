# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Shared fixtures: an isolated DDS domain per session, a private rclpy Context per test, weights.

Every test talks over real DDS on the loopback interface: a random ROS_DOMAIN_ID for the
session and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keep concurrent runs apart, and the
shipped Fast DDS profile for large images is on, as the docs tell users to run.
"""

from __future__ import annotations

import array
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(REPO / "config" / "fastdds_large_images.xml")

import rclpy  # noqa: E402  (after the DDS environment is set)
import torch  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from model_fixtures import TINY  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import CameraInfo, CompressedImage, Image  # noqa: E402
from stereo_msgs.msg import DisparityImage  # noqa: E402

from edgestereo_ros.model import build_model, save_weights  # noqa: E402
from edgestereo_ros.ros.node import ResilientExecutor  # noqa: E402

torch.set_num_threads(1)

TIMEOUT_S = 60.0
F_PX, BASELINE_M, CX_LEFT, CX_RIGHT = 500.0, 0.12, 320.0, 330.0


@pytest.fixture(scope="session")
def tiny_weights(tmp_path_factory) -> Path:
    """A small random-init network: fast enough for many pairs per test."""
    torch.manual_seed(0)
    return save_weights(
        build_model("lite", **TINY), tmp_path_factory.mktemp("weights") / "tiny.safetensors"
    )


@pytest.fixture(scope="session")
def lite_weights(tmp_path_factory) -> Path:
    """The full-width lite network (random init): slower than a burst of pairs."""
    torch.manual_seed(0)
    return save_weights(
        build_model("lite"), tmp_path_factory.mktemp("weights") / "lite.safetensors"
    )


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def stamp_of(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_of(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def image_msg(
    pixels: np.ndarray,
    encoding: str,
    stamp_ns: int,
    frame_id: str = "left_optical",
    pad: int = 0,
    bigendian: bool = False,
) -> Image:
    """An Image built by hand (not by the code under test): ``pad`` bytes after every row."""
    pixels = np.asarray(pixels)
    if pixels.dtype.itemsize > 1:
        pixels = pixels.astype(pixels.dtype.newbyteorder(">" if bigendian else "<"))
    rows = pixels.reshape(pixels.shape[0], -1).view(np.uint8)
    rows = np.concatenate([rows, np.full((rows.shape[0], pad), 0xAB, np.uint8)], axis=1)
    msg = Image(
        height=pixels.shape[0],
        width=pixels.shape[1],
        encoding=encoding,
        is_bigendian=bigendian,
        step=rows.shape[1],
    )
    msg.header.stamp = stamp_of(stamp_ns)
    msg.header.frame_id = frame_id
    msg.data = array.array("B", rows.tobytes())
    return msg


def compressed_msg(
    pixels: np.ndarray, codec: str, stamp_ns: int, frame_id: str = "left_optical", quality: int = 95
) -> CompressedImage:
    """A CompressedImage as compressed_image_transport writes it: colour encoded in BGR
    order, ``format`` '<encoding>; <codec> compressed <target>', the target named for colour
    only ('rgb8; jpeg compressed bgr8', 'mono8; png compressed '); built here with OpenCV,
    not by the code under test."""
    pixels = np.asarray(pixels)
    color = pixels.ndim == 3
    source = {(True, 1): "rgb8", (True, 2): "rgb16", (False, 1): "mono8", (False, 2): "mono16"}[
        (color, pixels.dtype.itemsize)
    ]
    target = source.replace("rgb", "bgr") if color else ""
    params = [cv2.IMWRITE_JPEG_QUALITY, quality] if codec == "jpeg" else []
    ok, data = cv2.imencode(
        ".jpg" if codec == "jpeg" else ".png", pixels[..., ::-1] if color else pixels, params
    )
    assert ok
    msg = CompressedImage(format=f"{source}; {codec} compressed {target}")
    msg.header.stamp = stamp_of(stamp_ns)
    msg.header.frame_id = frame_id
    msg.data = array.array("B", data.tobytes())
    return msg


def camera_info(
    stamp_ns: int, cx: float, tx: float, width: int = 640, height: int = 480
) -> CameraInfo:
    """Rectified CameraInfo; ``tx`` = -f * baseline on the right camera, 0 on the left."""
    msg = CameraInfo(width=width, height=height)
    msg.header.stamp = stamp_of(stamp_ns)
    msg.p = [F_PX, 0.0, cx, tx, 0.0, F_PX, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


def random_pair(
    height: int = 480, width: int = 640, shift: int = 8, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """A textured rgb8 pair whose right view is the left shifted by ``shift`` pixels."""
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (height, width + shift, 3), dtype=np.uint8)
    return np.ascontiguousarray(left[:, shift:]), np.ascontiguousarray(left[:, :width])


def spread5(disp: np.ndarray) -> np.ndarray:
    """max - min over each 5 x 5 window, edges replicated (written here, not taken from the
    package): what ``max_disparity_spread`` thresholds."""
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(disp, 2, mode="edge"), (5, 5))
    return windows.max(axis=(2, 3)) - windows.min(axis=(2, 3))


class Rig:
    """The node under test plus a peer node that feeds it and records what it publishes."""

    def __init__(
        self,
        context: Context,
        node,
        qos: QoSProfile | None = None,
        namespace: str = "",
        compressed: bool = False,
        raw: bool = False,
        connect: bool = True,
    ) -> None:
        """``connect`` False: do not wait for the node's outputs (an unconfigured lifecycle
        node has none yet)."""
        self.node = node
        self.closed = False
        self.compressed = compressed
        self.peer = rclpy.create_node("edgestereo_test_peer", namespace=namespace, context=context)
        qos = qos or QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        image_type, suffix = (CompressedImage, "/compressed") if compressed else (Image, "")
        base = "image_raw" if raw else "image_rect"
        self.pub_left = self.peer.create_publisher(image_type, f"left/{base}{suffix}", qos)
        self.pub_right = self.peer.create_publisher(image_type, f"right/{base}{suffix}", qos)
        self.pub_left_info = self.peer.create_publisher(CameraInfo, "left/camera_info", qos)
        self.pub_right_info = self.peer.create_publisher(CameraInfo, "right/camera_info", qos)
        self._lock = threading.Lock()
        self.received: dict[str, list] = {
            "disparity": [],
            "disparity_image": [],
            "edge": [],
            "diagnostics": [],
        }
        out_qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        for topic, msg_type in (
            ("disparity", DisparityImage),
            ("disparity_image", Image),
            ("edge", Image),
        ):
            self.peer.create_subscription(msg_type, topic, self._recorder(topic), out_qos)
        self.peer.create_subscription(
            DiagnosticArray, "/diagnostics", self._recorder("diagnostics"), 10
        )
        self.executor = ResilientExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()
        assert not connect or self.wait_for(self.connected), (
            "the test peer and the node did not discover each other"
        )

    def _recorder(self, topic: str) -> Callable:
        def record(msg) -> None:
            with self._lock:
                self.received[topic].append(msg)

        return record

    def connected(self) -> bool:
        pubs = (self.pub_left, self.pub_right, self.pub_left_info, self.pub_right_info)
        outputs = (self.node.pub_disparity, self.node.pub_disparity_image, self.node.pub_edge)
        return all(p.get_subscription_count() > 0 for p in pubs + outputs)

    def messages(self, topic: str) -> list:
        with self._lock:
            return list(self.received[topic])

    def wait_for(self, predicate: Callable[[], bool], timeout: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.02)
        return predicate()

    def send_info(self, stamp_ns: int = 0, width: int = 640, height: int = 480) -> None:
        self.pub_left_info.publish(camera_info(stamp_ns, CX_LEFT, 0.0, width, height))
        self.pub_right_info.publish(
            camera_info(stamp_ns, CX_RIGHT, -F_PX * BASELINE_M, width, height)
        )

    def send_pair(self, stamp_ns: int, left, right, right_stamp_ns: int | None = None) -> None:
        """Messages go as they are; arrays as rgb8 (a compressed rig: png) stamped ``stamp_ns``
        (right: ``right_stamp_ns``)."""
        right_ns = stamp_ns if right_stamp_ns is None else right_stamp_ns

        def message(pixels, stamp: int, frame_id: str):
            if not isinstance(pixels, np.ndarray):
                return pixels
            return (
                compressed_msg(pixels, "png", stamp, frame_id)
                if self.compressed
                else image_msg(pixels, "rgb8", stamp, frame_id)
            )

        left_msg, right_msg = (
            message(left, stamp_ns, "left_optical"),
            message(right, right_ns, "right_optical"),
        )
        self.pub_left.publish(left_msg)
        self.pub_right.publish(right_msg)

    def status(self):
        """The latest diagnostics status of the node, as (status, {key: value})."""
        arrays = self.messages("diagnostics")
        if not arrays:
            return None, {}
        status = arrays[-1].status[0]
        return status, {kv.key: kv.value for kv in status.values}

    def wait_status(self, predicate: Callable[[dict], bool], timeout: float = TIMEOUT_S):
        """The first new diagnostics report whose values satisfy
        ``predicate``, as (status, values)."""
        start = len(self.messages("diagnostics"))
        found = []

        def fresh_match() -> bool:
            for array_msg in self.messages("diagnostics")[start:]:
                values = {kv.key: kv.value for kv in array_msg.status[0].values}
                if predicate(values):
                    found.append((array_msg.status[0], values))
                    return True
            return False

        assert self.wait_for(fresh_match, timeout), (
            f"no diagnostics report matched; last: {self.status()}"
        )
        return found[0]

    def close(self) -> None:
        """Stop both nodes; a second call does nothing."""
        if self.closed:
            return
        self.closed = True
        self.executor.shutdown()
        self._thread.join(timeout=10)
        self.node.destroy_node()
        self.peer.destroy_node()


@pytest.fixture
def make_rig(context, tiny_weights):
    """``make_rig(**parameters)`` starts an EdgeStereoNode (tiny weights, 1 thread) and its peer."""
    from edgestereo_ros.ros.node import EdgeStereoNode

    rigs: list[Rig] = []

    def make(weights: Path | None = None, qos: QoSProfile | None = None, **parameters) -> Rig:
        values = {
            "weights": str(weights or tiny_weights),
            "num_threads": 1,
            "input_qos": "reliable",
            **parameters,
        }
        node = EdgeStereoNode(
            context=context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()]
        )
        rigs.append(
            Rig(
                context,
                node,
                qos,
                compressed=parameters.get("image_transport") == "compressed",
                raw=parameters.get("rectify", False),
            )
        )
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


def python_env(**extra: str) -> dict:
    """The environment for a child process: this interpreter's, with the session's DDS settings."""
    return {
        **os.environ,
        "PYTHONUNBUFFERED": "1",
        "PATH": os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""),
        **extra,
    }


class OutputReader:
    """Collects a child process's output lines on a thread, so waiting for one never blocks."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.process = process
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return "".join(self.lines)

    def wait_for(self, word: str, timeout: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if word in self.text:
                return True
            if self.process.poll() is not None:
                self._thread.join(timeout=5)
                return word in self.text
            time.sleep(0.05)
        return False

    def finish(self, timeout: float = TIMEOUT_S) -> int:
        """Wait for the process to exit (killing it after ``timeout``); returns its exit status."""
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._thread.join(timeout=5)
        return self.process.returncode
