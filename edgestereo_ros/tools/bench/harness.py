# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""What the e2e bench and the soak run the node with: an isolated DDS domain, a peer node
spinning on a thread, the feeder that sends it the Motorcycle pair at a fixed rate and records
what comes back, and the weights the node is started with.

Starting, waiting for and stopping the node process: ``edgestereo_ros.tools.node_process``.
"""

from __future__ import annotations

import os
import random
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from .inputs import motorcycle_pair
from .report import RANDOM_INIT

__all__ = [
    "JPEG_QUALITY",
    "PairFeeder",
    "isolated_dds",
    "spinning_peer",
    "node_weights",
    "stereo_messages",
]

E2E_DOMAINS = (120, 230)  # ROS_DOMAIN_ID drawn from here, away from the tests' 1..100
RAW_DISTORTION = [-0.1, 0.02, 0.0, 0.0, 0.0]  # --e2e-rectify: plumb_bob k1, k2, p1, p2, k3
JPEG_QUALITY = 95  # --e2e-transport compressed: compressed_image_transport's default jpeg_quality


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _image(pixels, compressed: bool):
    """rgb8 ``pixels`` as an Image, or as a jpeg CompressedImage."""
    import array

    import cv2
    from sensor_msgs.msg import CompressedImage, Image

    if compressed:
        jpeg = cv2.imencode(".jpg", pixels[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        image = CompressedImage(format="rgb8; jpeg compressed bgr8")
        image.data = array.array("B", jpeg[1].tobytes())
        return image
    height, width = pixels.shape[:2]
    image = Image(height=height, width=width, encoding="rgb8", step=3 * width)
    image.data = array.array("B", pixels.tobytes())
    return image


def _camera_info(width: int, height: int, f_px: float, tx: float, raw: bool):
    """A rectified camera's CameraInfo, or with ``raw`` a mildly distorting lens (plumb_bob),
    so that the node really remaps."""
    from sensor_msgs.msg import CameraInfo

    info = CameraInfo(
        height=height,
        width=width,
        p=[f_px, 0.0, width / 2, tx, 0.0, f_px, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
    )
    if raw:
        info.k = [f_px, 0.0, width / 2, 0.0, f_px, height / 2, 0.0, 0.0, 1.0]
        info.r = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
        info.distortion_model, info.d = "plumb_bob", RAW_DISTORTION
    return info


def stereo_messages(size: tuple[int, int], compressed: bool, raw: bool) -> list[tuple[str, object]]:
    """(topic, message) of the left image, left camera_info, right image, right camera_info:
    the Motorcycle pair at ``size`` with its focal length and baseline, stamps left unset."""
    from ...data.loaders import MOTORCYCLE_CALIB

    width, height = size
    f_px = MOTORCYCLE_CALIB.cam0[0, 0] * width / MOTORCYCLE_CALIB.width
    image_topic = ("image_raw" if raw else "image_rect") + ("/compressed" if compressed else "")
    messages = []
    for side, pixels, tx in zip(
        ("left", "right"),
        motorcycle_pair(width, height),
        (0.0, -f_px * MOTORCYCLE_CALIB.baseline / 1000.0),
    ):
        image, info = _image(pixels, compressed), _camera_info(width, height, f_px, tx, raw)
        for msg in (image, info):
            msg.header.frame_id = "camera_left_optical"
        messages += [(f"{side}/{image_topic}", image), (f"{side}/camera_info", info)]
    return messages


class PairFeeder:
    """Feeds the node one rgb8 pair (and camera_info) at a fixed rate; records
    outputs and diagnostics."""

    def __init__(
        self,
        context,
        size: tuple[int, int],
        qos_mode: str,
        rate_hz: float,
        points: bool = False,
        compressed: bool = False,
        raw: bool = False,
    ) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import PointCloud2
        from stereo_msgs.msg import DisparityImage

        from ...ros.qos import input_qos

        self.node = rclpy.create_node("edgestereo_bench_peer", context=context)
        qos = input_qos(qos_mode, 5)
        self.messages = [
            (self.node.create_publisher(type(msg), topic, qos), msg)
            for topic, msg in stereo_messages(size, compressed, raw)
        ]
        self.sent: list[int] = []  # stamp ns of every pair
        self.outputs: list[tuple[int, int]] = []  # (stamp ns, received ns) of every disparity
        self.reports: list[dict] = []  # the node's diagnostics values, in arrival order
        self.points: list[int] = []  # stamp ns of every points2 message
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.disparity = self.node.create_subscription(
            DisparityImage, "disparity", self._on_disparity, reliable
        )
        self.points_subscription = (
            self.node.create_subscription(PointCloud2, "points2", self._on_points, reliable)
            if points
            else None
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self._period_ns = round(1e9 / rate_hz)
        self._stop = threading.Event()
        self._feeder = threading.Thread(
            target=self._feed, name="edgestereo-bench-feeder", daemon=True
        )

    def _on_disparity(self, msg) -> None:
        self.outputs.append((_stamp_ns(msg.header.stamp), time.time_ns()))

    def _on_points(self, msg) -> None:
        self.points.append(_stamp_ns(msg.header.stamp))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith("edgestereo"):
                self.reports.append({kv.key: kv.value for kv in status.values})

    def connected(self) -> bool:
        outputs = [self.disparity] + (
            [self.points_subscription] if self.points_subscription is not None else []
        )
        return all(pub.get_subscription_count() > 0 for pub, _ in self.messages) and all(
            sub.get_publisher_count() > 0 for sub in outputs
        )

    def _feed(self) -> None:
        from builtin_interfaces.msg import Time

        due_ns = time.monotonic_ns()
        while not self._stop.is_set():
            stamp_ns = time.time_ns()
            stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
            messages = self.next_messages()
            for publisher, msg in messages:
                msg.header.stamp = stamp
                publisher.publish(msg)
            if messages:
                self.sent.append(stamp_ns)
            due_ns += self._period_ns
            if due_ns < time.monotonic_ns() - self._period_ns:
                due_ns = time.monotonic_ns()  # fell a whole period behind: skip, as a camera would
            self._stop.wait(max(0, due_ns - time.monotonic_ns()) / 1e9)

    def next_messages(self) -> list:
        """What the next period publishes, as (publisher, message): the pair and both camera
        infos (a subclass may send other messages, or none during an outage)."""
        return self.messages

    def start(self) -> None:
        self._feeder.start()

    def stop(self) -> None:
        self._stop.set()
        self._feeder.join()


def node_weights(weights: Path | None, tmp: Path) -> tuple[str, str]:
    """(path for the node's 'weights' parameter, label); random lite weights
    when none are shipped."""
    import torch

    from ...model import build_model, save_weights
    from ...model.predictor import DEFAULT_WEIGHTS, shipped_or_path

    if weights is not None:
        path = shipped_or_path(weights)
        if not path.is_file():
            raise ValueError(f"--weights {weights} does not exist")
        return str(path), path.name
    if DEFAULT_WEIGHTS.is_file():
        return str(DEFAULT_WEIGHTS), DEFAULT_WEIGHTS.name
    torch.manual_seed(0)
    return str(save_weights(build_model("lite"), tmp / "lite_random_init.safetensors")), RANDOM_INIT


@contextmanager
def isolated_dds():
    """This process and its children on a random ROS_DOMAIN_ID, localhost only, with the
    large-image Fast DDS profile; yields the domain and restores the environment after."""
    from ...ros.qos import fastdds_profile_path

    domain = random.SystemRandom().randint(*E2E_DOMAINS)
    dds_env = {
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(fastdds_profile_path()),
    }
    saved_env = {key: os.environ.get(key) for key in dds_env}
    os.environ.update(dds_env)
    try:
        yield domain
    finally:
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextmanager
def spinning_peer(domain: int, make_peer):
    """An rclpy context on ``domain`` with ``make_peer(context)``'s node spinning on a thread;
    yields the peer and shuts the context down after."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    executor = None
    try:
        rclpy.init(context=context, domain_id=domain)
        peer = make_peer(context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer.node)
        threading.Thread(target=executor.spin, name="edgestereo-bench-spin", daemon=True).start()
        yield peer
    finally:
        if executor is not None:
            executor.shutdown()
        context.try_shutdown()
