# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""EdgeStereoNode: a synchronized stereo pair in (rectified, or raw or compressed ones it rectifies
or decodes); disparity, edge map, confidence, depth, point cloud and diagnostics out.

Topics and parameters follow stereo_image_proc's DisparityNode, and for ``points2`` its
PointCloudNode. The network runs on inference threads (``inference_workers``) that each take
the newest pair and publish in the order they took them (docs/NODE.md).
"""

from __future__ import annotations

import platform
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import cv2
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy._rclpy_pybind11 import RCLError
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.time import Time
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from ..model import WeightsError
from ..model.predictor import STEP_MEDIAN_WEIGHTINGS
from ..stereo.allocator import retain_freed_memory
from ..stereo.backends import NODE_BACKENDS
from ..stereo.camera import ImageError, has_projection, projection
from ..stereo.invalidation import WINDOW as SPREAD_WINDOW
from ..stereo.options import PredictorOptions
from ..stereo.pipeline import OutputSelection
from ..stereo.rate_control import OperatingPoint, RateController, operating_points
from ..stereo.rectification import StereoRectifier
from ..stereo.sync import LEFT, RIGHT, InOrder, LatestSlot, StereoSynchronizer
from ..stereo.workers import MAX_AUTO_WORKERS, describe_workers, name_os_thread
from .compressed import COMPRESSED_SUFFIX, check_compressed, decode_compressed
from .conversions import MAX_IMAGE_PIXELS, image_to_array, validate_pair, validate_sizes
from .diagnostics import DiagnosticsReporter, NodeStats, StageTimes, Throttle
from .outputs import CloudLayout, PairOutputs, pair_outputs
from .qos import INPUT_QOS_MODES, describe, input_qos, output_qos

__all__ = [
    "EdgeStereoNode",
    "ResilientExecutor",
    "PARAMETERS",
    "spin_node",
    "main",
]

# base topics; image_transport compressed adds /compressed
IMAGE_TOPICS = ("left/image_rect", "right/image_rect")
RAW_IMAGE_TOPICS = ("left/image_raw", "right/image_raw")  # with rectify
IMAGE_TRANSPORTS = ("raw", "compressed")
INFO_TOPICS = ("left/camera_info", "right/camera_info")
OUTPUT_DEPTH = 5
# Python's GIL switch interval in the node process (default 5 ms): every eager torch op releases
# the GIL and must win it back from the executor thread (docs/NODE.md, "CPU threads and the GIL")
GIL_SWITCH_INTERVAL_S = 0.0005
# the parameters that decide the network's cost (rate_control.py)
RATE_PARAMETERS = (
    "target_rate_hz",
    "min_inference_scale",
    "inference_scale",
    "camera_refinement",
    "step_median",
)
QOS_REFRESH_S = 0.5
FUSION_PARAMETERS = ("sgbm_fusion", "sgbm_num_disparities")  # as OutputSelection's fields


class Spec(NamedTuple):
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    constraints: str = ""  # what a range cannot say, for 'ros2 param describe'


PARAMETERS: dict[str, Spec] = {
    "weights": Spec(
        "",
        "weights file (.safetensors); '' = the shipped default; 'fast', 'quarter' = the other "
        "shipped files",
        read_only=True,
    ),
    "inference_workers": Spec(
        0,
        "pairs the network runs on side by side, one thread each, published in order; "
        f"0 = one per usable core, at most {MAX_AUTO_WORKERS}",
        0,
        64,
        read_only=True,
    ),
    "num_threads": Spec(
        0,
        "torch threads per worker; 0 = the usable cores shared among the workers, at least 1 "
        "(one fewer for a single worker)",
        0,
        256,
        read_only=True,
    ),
    "backend": Spec(
        "trace",
        "how torch runs the network: trace = a TorchScript graph per image size, traced on the "
        "first pair; eager = plain PyTorch",
        read_only=True,
        constraints=f"one of {', '.join(NODE_BACKENDS)}",
    ),
    "inference_scale": Spec(
        0.0,
        "network input size / image size; 0.0 = the weights' own default",
        0.0,
        1.0,
        constraints="0.0 or 0.1..1.0",
    ),
    "camera_refinement": Spec(
        True,
        "run the weights' camera refinement on the image's own grid where it has work; "
        "false = the network's estimate upsampled",
    ),
    "step_median": Spec(
        True,
        "run the weights' image-guided weighted median near disparity steps; false = off",
    ),
    "step_median_weighting": Spec(
        STEP_MEDIAN_WEIGHTINGS[0],
        "what weighs the median's samples: colour, or confidence (the weights' head, every pair)",
        constraints=f"one of {', '.join(STEP_MEDIAN_WEIGHTINGS)}",
    ),
    "target_rate_hz": Spec(
        0.0,
        "hold this output rate by dropping step_median, then inference_scale, then "
        "camera_refinement; 0.0 = off",
        0.0,
        1000.0,
    ),
    "min_inference_scale": Spec(
        0.4,
        "the lowest inference_scale target_rate_hz may choose",
        0.1,
        1.0,
    ),
    "publish_edge": Spec(True, "publish the edge probability map on 'edge'"),
    "publish_confidence": Spec(
        False, "publish the per-pixel confidence in [0, 1] on 'confidence' (32FC1)"
    ),
    "max_disparity_spread": Spec(
        0.0,
        "mark pixels whose disparity spans more than this many px in their "
        f"{SPREAD_WINDOW}x{SPREAD_WINDOW} neighbourhood invalid; 0.0 = every pixel valid",
        0.0,
        1000.0,
    ),
    "min_confidence": Spec(
        0.0,
        "mark pixels whose confidence is below this invalid; 0.0 = off",
        0.0,
        1.0,
    ),
    "sgbm_fusion": Spec(
        False,
        "replace the network's disparity with StereoSGBM's where SGBM is confident and the "
        "images support it",
    ),
    "sgbm_num_disparities": Spec(
        0,
        "SGBM's disparity range for sgbm_fusion; 0 = from the network's own output",
        0,
        4096,
        constraints="0 or a multiple of 16",
    ),
    "publish_depth": Spec(
        False,
        "publish the depth image 'depth' (32FC1, metres; needs both camera_info topics)",
    ),
    "publish_points": Spec(
        False,
        "publish the organized point cloud 'points2' (x, y, z in the left optical frame; needs "
        "both camera_info topics)",
    ),
    "use_color": Spec(True, "'points2' carries the left image's colour in an rgb field"),
    "avoid_point_cloud_padding": Spec(
        False,
        "'points2' without alignment padding: 16 instead of 32 bytes a point (12 instead of 16 "
        "without colour)",
    ),
    "max_image_pixels": Spec(
        MAX_IMAGE_PIXELS, "larger images are rejected (width x height)", 1, 1_000_000_000
    ),
    "approximate_sync": Spec(False, "pair left and right by nearest stamp instead of equal stamps"),
    "approximate_sync_tolerance_seconds": Spec(
        0.01, "largest stamp difference of an approximate pair", 0.0, 10.0
    ),
    "queue_size": Spec(
        5,
        "frames per side waiting for a partner; also the subscription depth",
        1,
        1000,
        read_only=True,
    ),
    "image_transport": Spec(
        "raw",
        "how the images arrive, as image_transport: raw = sensor_msgs/Image; compressed = "
        "CompressedImage on <topic>/compressed",
        read_only=True,
        constraints=f"one of {', '.join(IMAGE_TRANSPORTS)}",
    ),
    "rectify": Spec(
        False,
        "the inputs are unrectified, on left/image_raw and right/image_raw: rectify each with its "
        "camera_info as image_proc does",
        read_only=True,
    ),
    "input_qos": Spec(
        "auto",
        "QoS of the inputs; auto = match the publishers, like rosbag2",
        read_only=True,
        constraints=f"one of {', '.join(INPUT_QOS_MODES)}",
    ),
}


def _descriptor(name: str, spec: Spec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(
        name=name,
        description=spec.description,
        read_only=spec.read_only,
        additional_constraints=spec.constraints,
    )
    if isinstance(spec.default, float):
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(spec.low), to_value=float(spec.high), step=0.0)
        ]
    elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
        descriptor.integer_range = [
            IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)
        ]
    return descriptor


def validate_parameters(parameters: list[Parameter]) -> SetParametersResult:
    """The checks a descriptor range cannot express; rclpy checks ranges and types first."""
    choices = {
        "backend": NODE_BACKENDS,
        "step_median_weighting": STEP_MEDIAN_WEIGHTINGS,
        "image_transport": IMAGE_TRANSPORTS,
        "input_qos": INPUT_QOS_MODES,
    }
    for parameter in parameters:
        if parameter.name == "inference_scale" and 0.0 < parameter.value < 0.1:
            return SetParametersResult(
                successful=False,
                reason="inference_scale must be 0.0 (weights default) or in [0.1, 1.0], got "
                f"{parameter.value}",
            )
        if parameter.name == "sgbm_num_disparities" and parameter.value % 16:
            return SetParametersResult(
                successful=False,
                reason="sgbm_num_disparities must be 0 (from the network's output) or a multiple "
                f"of 16, got {parameter.value}",
            )
        allowed = choices.get(parameter.name)
        if allowed is not None and parameter.value not in allowed:
            return SetParametersResult(
                successful=False,
                reason=f"{parameter.name} must be one of {', '.join(allowed)}, got "
                f"'{parameter.value}'",
            )
    return SetParametersResult(successful=True)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Job(NamedTuple):
    """A checked pair waiting for the network: the left header and two numpy views ([H, W] or
    [H, W, 3]), or, with image_transport compressed, the two CompressedImage messages: they are
    decoded by an inference thread, so pairs dropped for a newer one are never decoded."""

    header: Header
    left: Any
    right: Any


class Inferred(NamedTuple):
    """A pair through the pipeline, its messages built, waiting for its turn to be published."""

    job: Job
    outputs: PairOutputs


class EdgeStereoNode(Node):
    """The ``edgestereo`` node; ``kwargs`` go to ``Node`` (e.g. ``parameter_overrides``)."""

    def __init__(self, *, start: bool = True, **kwargs) -> None:
        """Declare the parameters and, unless ``start`` is False (the lifecycle node), configure
        and activate at once."""
        super().__init__("edgestereo", **kwargs)
        self.add_on_set_parameters_callback(validate_parameters)
        for name, spec in PARAMETERS.items():
            self.declare_parameter(name, spec.default, _descriptor(name, spec))
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.predictor = None
        self.processing = False
        self._workers: list[threading.Thread] = []
        self._subscriptions_by_topic: dict[str, tuple[Any, Any, Any]] = {}
        self._qos_timer = None
        # dropped pairs of earlier activations, with those waiting or in inference at the end
        self._dropped_earlier = 0
        if start:
            self.configure_pipeline()
            self.activate_pipeline()

    def configure_pipeline(self) -> None:
        """Load and check the weights, build the synchronizer and statistics, and declare the
        outputs and /diagnostics (a lifecycle node's configure). Raises WeightsError."""
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        options = PredictorOptions(
            p["weights"],
            p["backend"],
            p["inference_scale"] or None,
            p["camera_refinement"],
            p["step_median"],
            p["step_median_weighting"],
            p["num_threads"] or None,
            p["inference_workers"] or None,
        )
        self._worker_count = options.worker_count
        self.predictor = options.load()
        self._rate_lock = threading.Lock()
        self._configure_rate_control()
        self._backend = p["backend"]
        self.publish_edge = p["publish_edge"]
        self.publish_confidence = p["publish_confidence"]
        self.max_disparity_spread = p["max_disparity_spread"]
        self.min_confidence = p["min_confidence"]
        self.fusion = {name: p[name] for name in FUSION_PARAMETERS}
        self.outputs_3d = {
            name: p[name]
            for name in (
                "publish_depth",
                "publish_points",
                "use_color",
                "avoid_point_cloud_padding",
            )
        }
        self.max_image_pixels = p["max_image_pixels"]
        self._sync_lock = threading.Lock()
        self.sync = StereoSynchronizer(
            p["queue_size"], p["approximate_sync"], p["approximate_sync_tolerance_seconds"]
        )
        self.stats = NodeStats()
        self._throttle = Throttle()
        self._infos: list[CameraInfo | None] = [None, None]
        self.stage_times = StageTimes()
        self._image_size: tuple[int, int] | None = None
        self.compressed = p["image_transport"] == "compressed"
        self.rectifier = StereoRectifier() if p["rectify"] else None
        base_topics = RAW_IMAGE_TOPICS if p["rectify"] else IMAGE_TOPICS
        self.image_topics = (
            tuple(topic + COMPRESSED_SUFFIX for topic in base_topics)
            if self.compressed
            else base_topics
        )
        self._names = {
            topic: self.resolve_topic_name(topic) for topic in self.image_topics + INFO_TOPICS
        }
        self.pub_disparity = self._output(DisparityImage, "disparity")
        self.pub_disparity_image = self._output(Image, "disparity_image")
        self.pub_edge = self._output(Image, "edge")
        self.pub_confidence = self._output(Image, "confidence")
        self.pub_depth = self._output(Image, "depth")
        self.pub_points = self._output(PointCloud2, "points2")
        self._publishers_by_output = {
            "disparity": self.pub_disparity,
            "disparity_image": self.pub_disparity_image,
            "edge": self.pub_edge,
            "confidence": self.pub_confidence,
            "depth": self.pub_depth,
            "points2": self.pub_points,
        }
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.input_qos_mode = p["input_qos"]
        self._depth = p["queue_size"]
        self._inputs = MutuallyExclusiveCallbackGroup()
        self._timer_group = MutuallyExclusiveCallbackGroup()
        model = f"{self.predictor.name} ({Path(self.predictor.source).name})"
        self._reporter = DiagnosticsReporter(
            self.get_name(),
            f"cpu {platform.machine()}",
            model,
            torch.get_num_threads(),
            self._worker_count,
        )
        self._diagnostics_timer = self._wall_timer(1.0, self._publish_diagnostics)

    def _output(self, msg_type, topic: str):
        """One output publisher, through ``_make_publisher``."""
        return self._make_publisher(
            msg_type,
            topic,
            output_qos(OUTPUT_DEPTH),
            qos_overriding_options=QoSOverridingOptions.with_default_policies(),
        )

    def _make_publisher(self, *args, **kwargs):
        """A plain publisher (the managed node makes lifecycle publishers instead)."""
        return self.create_publisher(*args, **kwargs)

    def _destroy_output(self, pub) -> None:
        self.destroy_publisher(pub)

    def _wall_timer(self, period_s: float, callback):
        # keeps ticking while a simulated clock is paused
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        return self.create_timer(period_s, callback, callback_group=self._timer_group, clock=wall)

    def activate_pipeline(self) -> None:
        """Subscribe to the inputs and start the inference threads (a lifecycle node's
        activate)."""
        self.slot: LatestSlot[Job] = LatestSlot()
        self._order = InOrder()
        callbacks = (self._on_left, self._on_right, self._on_left_info, self._on_right_info)
        image_type = CompressedImage if self.compressed else Image
        for topic, msg_type, callback in zip(
            self.image_topics + INFO_TOPICS,
            (image_type, image_type, CameraInfo, CameraInfo),
            callbacks,
        ):
            self._subscribe(topic, msg_type, callback, input_qos(self.input_qos_mode, self._depth))
        if self.input_qos_mode == "auto":
            self._qos_timer = self._wall_timer(QOS_REFRESH_S, self._refresh_input_qos)
        self.processing = True
        self._workers = [
            threading.Thread(
                target=self._run_worker, args=(i,), name=f"edgestereo-inference-{i}", daemon=True
            )
            for i in range(self._worker_count)
        ]
        for worker in self._workers:
            worker.start()
        self.get_logger().info(
            f"ready: {self.predictor.name} from {self.predictor.source} ({self._backend} "
            f"backend), inference at {self.predictor.inference_scale:g} x image size, "
            f"{describe_workers(self._worker_count, torch.get_num_threads())}; waiting for "
            f"{self._names[self.image_topics[0]]} and {self._names[self.image_topics[1]]}"
        )

    def deactivate_pipeline(self) -> None:
        """Stop processing: unsubscribe, drop the waiting pair and any pair in inference (both
        counted as dropped) and stop the inference threads; the model stays loaded."""
        self.processing = False
        for subscription, _, _ in self._subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        self._subscriptions_by_topic = {}
        if self._qos_timer is not None:
            self.destroy_timer(self._qos_timer)
            self._qos_timer = None
        pending = self.slot.close()
        for worker in self._workers:
            worker.join()
        self._workers = []
        self._dropped_earlier += self.slot.dropped + pending

    def cleanup_pipeline(self) -> None:
        """Destroy the outputs and timers and free the model (a lifecycle node's cleanup)."""
        self.destroy_timer(self._diagnostics_timer)
        for pub in self._publishers_by_output.values():
            self._destroy_output(pub)
        self.destroy_publisher(self.pub_diagnostics)
        self.predictor = None

    def _subscribe(self, topic: str, msg_type, callback, qos) -> None:
        overrides = (
            None if self.input_qos_mode == "auto" else QoSOverridingOptions.with_default_policies()
        )
        subscription = self.create_subscription(
            msg_type,
            topic,
            callback,
            qos,
            callback_group=self._inputs,
            qos_overriding_options=overrides,
        )
        self._subscriptions_by_topic[topic] = (subscription, msg_type, callback)

    def _refresh_input_qos(self) -> None:
        """``input_qos: auto``: resubscribe a topic whose publishers now call for other QoS."""
        for topic, (subscription, msg_type, callback) in list(self._subscriptions_by_topic.items()):
            publishers = self.get_publishers_info_by_topic(self._names[topic])
            wanted, qos = input_qos("auto", self._depth, publishers), subscription.qos_profile
            if publishers and (wanted.reliability, wanted.durability) != (
                qos.reliability,
                qos.durability,
            ):
                self.destroy_subscription(subscription)
                self._subscribe(topic, msg_type, callback, wanted)
                self.get_logger().info(
                    f"{self._names[topic]}: publishers changed, subscribing {describe(wanted)}"
                )

    def input_qos_of(self, topic: str) -> str:
        """Current QoS of an input ('left/image_rect', or 'left/image_rect/compressed'...),
        as 'reliable/volatile', or 'none' while not subscribed (inactive)."""
        subscribed = self._subscriptions_by_topic.get(topic)
        return describe(subscribed[0].qos_profile) if subscribed else "none"

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        if self.predictor is None:  # not configured: configure reads every parameter
            return
        values = {parameter.name: parameter.value for parameter in parameters}
        self.publish_edge = values.get("publish_edge", self.publish_edge)
        self.publish_confidence = values.get("publish_confidence", self.publish_confidence)
        self.max_disparity_spread = values.get("max_disparity_spread", self.max_disparity_spread)
        self.min_confidence = values.get("min_confidence", self.min_confidence)
        self.fusion = {name: values.get(name, value) for name, value in self.fusion.items()}
        self.outputs_3d = {name: values.get(name, value) for name, value in self.outputs_3d.items()}
        self.max_image_pixels = values.get("max_image_pixels", self.max_image_pixels)
        if "step_median_weighting" in values:
            self.predictor.step_median_weighting = values["step_median_weighting"]
        if set(RATE_PARAMETERS) & set(values):
            self._configure_rate_control()
        if {"approximate_sync", "approximate_sync_tolerance_seconds"} & set(values):
            with self._sync_lock:
                self.sync.configure(
                    self.sync.queue_size,
                    self.get_parameter("approximate_sync").value,
                    self.get_parameter("approximate_sync_tolerance_seconds").value,
                )

    def _configure_rate_control(self) -> None:
        """``target_rate_hz`` > 0: a RateController over the weights' operating points, from
        their default; 0: none, and ``inference_scale``, ``camera_refinement`` and
        ``step_median`` apply."""
        values = {name: self.get_parameter(name).value for name in RATE_PARAMETERS}
        config = self.predictor.model.config
        refine = values["camera_refinement"] and bool(config.camera_refinement)
        median = values["step_median"] and bool(config.step_median)
        with self._rate_lock:
            if values["target_rate_hz"] <= 0:
                self.rate_control = None
                scale = values["inference_scale"] or config.inference_scale
                point = OperatingPoint(scale, refine, median)
            else:
                lowest = min(values["min_inference_scale"], config.inference_scale)
                points = operating_points(config.inference_scale, lowest, refine, median)
                self.rate_control = RateController(
                    values["target_rate_hz"], points, self._worker_count
                )
                point = points[0]
            self._use(point)

    def _use(self, point: OperatingPoint) -> None:
        """Run the predictor at ``point``."""
        self.predictor.inference_scale = point.scale
        self.predictor.refines_on_camera_grid = point.refine
        self.predictor.applies_step_median = point.median

    def _hold_rate(self, inference_ms: float) -> None:
        """Feed ``target_rate_hz``'s controller one pair's time; apply a new operating point."""
        with self._rate_lock:
            point = self.rate_control.update(inference_ms) if self.rate_control else None
            if point is None:
                return
            self._use(point)
            capacity = self.rate_control.workers * 1e3 / max(inference_ms, 1e-3)
        self.get_logger().info(
            f"target_rate_hz {self.rate_control.target_hz:g} (about {capacity:.1f} Hz at the "
            f"last pair): now inference_scale {point.scale:g}, camera refinement "
            f"{'on' if point.refine else 'off'}, step median {'on' if point.median else 'off'}"
        )

    def _rate_report(self) -> str:
        control = self.rate_control
        if control is None:
            return "off"
        return (
            f"target {control.target_hz:g} Hz: point {control.level + 1} of "
            f"{len(control.points)}, {control.changes} changes"
        )

    def _on_left(self, msg: Image | CompressedImage) -> None:
        self._on_image(LEFT, msg)

    def _on_right(self, msg: Image | CompressedImage) -> None:
        self._on_image(RIGHT, msg)

    def _on_left_info(self, msg: CameraInfo) -> None:
        self._infos[LEFT] = msg

    def _on_right_info(self, msg: CameraInfo) -> None:
        self._infos[RIGHT] = msg

    def _on_image(self, side: int, msg: Image | CompressedImage) -> None:
        if not self.processing:  # a callback already under way when deactivating
            return
        start = time.perf_counter()
        self._receive(side, msg)
        self.stage_times.add("receive", (time.perf_counter() - start) * 1e3)

    def _receive(self, side: int, msg: Image | CompressedImage) -> None:
        """Pair ``msg`` with its partner; a complete pair is checked and handed to the
        inference threads (compressed ones still encoded)."""
        self.stats.frame(side)
        with self._sync_lock:
            pair = self.sync.add(side, _stamp_ns(msg), msg)
        if pair is None:
            return
        self.stats.pair()
        if not self._outputs_wanted():
            self.stats.idle()
            return
        left_topic, right_topic = (self._names[topic] for topic in self.image_topics)
        try:
            if self.compressed:
                left_size = check_compressed(pair.left, self.max_image_pixels, left_topic)
                validate_sizes(
                    left_size,
                    check_compressed(pair.right, self.max_image_pixels, right_topic),
                    left_topic,
                    right_topic,
                )
                self.slot.put(Job(pair.left.header, pair.left, pair.right))
                return
            left = image_to_array(pair.left, self.max_image_pixels, left_topic)
            right = image_to_array(pair.right, self.max_image_pixels, right_topic)
            validate_pair(left, right, left_topic, right_topic)
        except ImageError as exc:
            self._reject(exc)
            return
        self.slot.put(Job(pair.left.header, left, right))

    def _outputs_wanted(self) -> bool:
        """Whether anyone subscribes to an output this node publishes; pairs nobody would
        receive are counted, not run (as stereo_image_proc's DisparityNode)."""
        wanted = [self.pub_disparity, self.pub_disparity_image]
        wanted += [self.pub_edge] if self.publish_edge else []
        wanted += [self.pub_confidence] if self.publish_confidence else []
        wanted += [
            pub
            for key, pub in (("publish_depth", self.pub_depth), ("publish_points", self.pub_points))
            if self.outputs_3d[key]
        ]
        return any(pub.get_subscription_count() > 0 for pub in wanted)

    def _reject(self, exc: ImageError) -> None:
        self.stats.rejected(str(exc))
        held = self._throttle.ready(exc.kind, time.monotonic())
        if held is not None:
            self.get_logger().warning(
                f"rejected input: {exc}" + (f" ({held} more like it not logged)" if held else "")
            )

    def _run_worker(self, index: int) -> None:
        """One inference thread: takes the newest pair, runs it beside the other workers, then
        publishes it in its turn, the order the pairs were taken (a failed pair passes its turn)."""
        name_os_thread(f"edgestereo-inf{index}")
        while (taken := self.slot.take()) is not None:
            number, job = taken
            inferred = self._handled(job, "inference", self._process, job)
            with self._order.turn(number):
                if inferred is not None:
                    self._handled(job, "publishing", self._publish, inferred)

    def _handled(self, job: Job, step_name: str, step, *args):
        """``step(*args)``, or None where it failed: bad input is rejected, an inference or
        publishing error counted and logged with the pair's stamp (quietly while shutting down)."""
        try:
            return step(*args)
        except ImageError as exc:
            self._reject(exc)
        except (RuntimeError, ValueError, cv2.error) as exc:
            if self.context.ok():  # else shutting down: the publishers are gone
                self.stats.rejected(f"{step_name} failed: {exc}")
                stamp = f"{job.header.stamp.sec}.{job.header.stamp.nanosec:09d}"
                self.get_logger().error(
                    f"{step_name} failed on the pair stamped {stamp}: {exc}",
                    throttle_duration_sec=5.0,
                )
        return None

    def _prepare(self, job: Job, infos: tuple[CameraInfo | None, CameraInfo | None]) -> Job:
        """The pair as the network takes it, on an inference thread: compressed images decoded
        (``_on_image`` checked their headers and sizes), raw camera images (``rectify``)
        rectified with ``infos``."""
        left_topic, right_topic = (self._names[topic] for topic in self.image_topics)
        if self.compressed:
            start = time.perf_counter()
            job = job._replace(
                left=decode_compressed(job.left, left_topic),
                right=decode_compressed(job.right, right_topic),
            )
            self.stage_times.add("decode", (time.perf_counter() - start) * 1e3)
        if self.rectifier is not None:
            start = time.perf_counter()
            left, right = self.rectifier(
                job.left,
                job.right,
                infos,
                (left_topic, right_topic),
                [self._names[topic] for topic in INFO_TOPICS],
            )
            job = job._replace(left=left, right=right)
            self.stage_times.add("rectify", (time.perf_counter() - start) * 1e3)
        return job

    def _selection(self) -> OutputSelection:
        """The outputs this pair is taken to: confidence, depth and points2 only while someone
        listens (``min_confidence`` needs the confidence regardless)."""
        return OutputSelection(
            edge=self.publish_edge,
            depth=self.outputs_3d["publish_depth"] and self.pub_depth.get_subscription_count() > 0,
            points=(
                self.outputs_3d["publish_points"] and self.pub_points.get_subscription_count() > 0
            ),
            max_disparity_spread=self.max_disparity_spread,
            confidence=self.publish_confidence and self.pub_confidence.get_subscription_count() > 0,
            min_confidence=self.min_confidence,
            **self.fusion,
        )

    def _process(self, job: Job) -> Inferred:
        """The pair prepared, through the pipeline and into messages, beside the other workers."""
        infos = tuple(self._infos)  # one calibration for the whole pair, whatever arrives meanwhile
        job = self._prepare(job, infos)
        layout = CloudLayout(
            self.outputs_3d["use_color"], self.outputs_3d["avoid_point_cloud_padding"]
        )
        outputs = pair_outputs(
            self.predictor, job.left, job.right, job.header, infos, self._selection(), layout
        )
        self.stats.processed()
        for stage, ms in outputs.result.timings_ms.items():
            self.stage_times.add(stage, ms)
        self.stage_times.add("build", outputs.build_ms)
        if outputs.result.missing_camera:
            names = " and ".join(self._names[topic] for topic in INFO_TOPICS)
            self.get_logger().warning(
                f"depth and points2 not published: they need {names} with projection matrices P "
                "and a baseline",
                throttle_duration_sec=5.0,
            )
        return Inferred(job, outputs)

    def _publish(self, inferred: Inferred) -> None:
        """The pair's messages (disparity, disparity_image, edge, confidence, depth, points2), in
        its turn."""
        if not self.processing:  # deactivated while this pair was in inference
            self._dropped_earlier += 1
            return
        start = time.perf_counter()
        job, outputs = inferred.job, inferred.outputs
        for name, msg in outputs.messages.items():
            self._publishers_by_output[name].publish(msg)
        latency_ms = (
            self.get_clock().now()
            - Time.from_msg(job.header.stamp, clock_type=self.get_clock().clock_type)
        ).nanoseconds / 1e6
        disparity = outputs.result.disparity
        self._image_size = disparity.shape
        inference_ms = outputs.result.timings_ms["inference"]
        self.stats.published(
            inference_ms, latency_ms, self.predictor.inference_size(*disparity.shape)
        )
        self._hold_rate(inference_ms)
        self.stage_times.add("publish", (time.perf_counter() - start) * 1e3)

    def _camera_warnings(self) -> list[str]:
        warnings = []
        for side, topic in ((LEFT, INFO_TOPICS[0]), (RIGHT, INFO_TOPICS[1])):
            info = self._infos[side]
            name = self._names[topic]
            if info is None:
                warnings.append(
                    f"no {name} received yet"
                    + (": disparity f and t are 0" if side == RIGHT else "")
                )
            elif not has_projection(info):
                what = "no projection matrix P" if info.p[0] == 0.0 else "a non-finite P"
                warnings.append(
                    f"{name} has {what}" + (": disparity f and t are 0" if side == RIGHT else "")
                )
            elif side == RIGHT and info.p[3] >= 0.0:
                warnings.append(
                    f"{name} has P[3] = {info.p[3]:g}, but a right camera's is -fx * baseline < "
                    "0: are left and right swapped?"
                )
            elif (
                self._image_size
                and info.width
                and ((described := projection(info)).height, described.width) != self._image_size
            ):
                warnings.append(
                    f"{name} is for {described.width}x{described.height} images (binning and ROI "
                    f"applied) but the images are {self._image_size[1]}x{self._image_size[0]}"
                )
        return warnings

    def _stages(self) -> list[str]:
        """The stages a pair goes through with the current parameters, in order."""
        outputs_3d = self.outputs_3d["publish_depth"] or self.outputs_3d["publish_points"]
        return [
            stage
            for stage, on in (
                ("receive", True),
                ("decode", self.compressed),
                ("rectify", self.rectifier is not None),
                ("sgbm_fusion", self.fusion["sgbm_fusion"]),
                ("build", True),
                ("depth/points2", outputs_3d),
                ("publish", True),
            )
            if on
        ]

    def _publish_diagnostics(self) -> None:
        with self._sync_lock:
            unmatched = self.sync.unmatched
        dropped = self._dropped_earlier + (self.slot.dropped if self.processing else 0)
        snap = self.stats.snapshot(dropped=dropped, unmatched=unmatched)
        refinement = self.predictor.camera_refinement_state
        refinement = "off (camera_refinement false)" if refinement == "off" else refinement
        median = self.predictor.step_median_state
        if median == "off":
            asked = self.get_parameter("step_median").value
            median = "off (target_rate_hz)" if asked else "off (step_median false)"
        extra = [
            ("input qos", ", ".join(f"{t}: {self.input_qos_of(t)}" for t in self.image_topics)),
            ("camera refinement", refinement),
            ("step median", median),
            ("confidence source", self._confidence_report()),
            ("inference scale", f"{self.predictor.inference_scale:g}"),
            ("rate control", self._rate_report()),
        ]
        extra += [(f"{stage} ms mean", self.stage_times.mean(stage)) for stage in self._stages()]
        status = self._reporter.status(
            snap, time.monotonic(), self._camera_warnings(), extra, self.lifecycle_state()
        )
        self.pub_diagnostics.publish(
            DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[status])
        )

    def _confidence_report(self) -> str:
        """Where the confidence comes from now (``head`` or ``spread``), or why there is none."""
        if self.publish_confidence or self.min_confidence > 0:
            return self.predictor.confidence_source
        return "off (publish_confidence false, min_confidence 0)"

    def lifecycle_state(self) -> str | None:
        """The managed state for /diagnostics; None for this unmanaged node."""
        return None

    def destroy_node(self) -> None:
        """Stop the inference threads (each finishes the pair it holds), then the node."""
        if self.processing:
            self.deactivate_pipeline()
        super().destroy_node()


class ResilientExecutor(SingleThreadedExecutor):
    """The node's executor: one thread, which outlives a subscription destroyed under it.

    One thread, because callbacks only convert and hand pairs to the inference threads: the
    executor threads of a MultiThreadedExecutor cost more than twice the CPU and compete with
    inference for the GIL (end to end at 30 Hz, 640x480, 4 runs each: 10.6-12.7 vs 13.0-13.5 Hz;
    inference p95 108 vs 80 ms in one same-run comparison). ``input_qos: auto`` replaces a
    subscription from a timer callback when the publishers change; the executor may then still hold
    that subscription from the wait set it built, and taking from it raises InvalidHandle. The next
    turn builds the wait set afresh.
    """

    def spin_once(self, timeout_sec: float | None = None) -> None:
        try:
            super().spin_once(timeout_sec)
        except InvalidHandle:
            pass


def _shutdown() -> None:
    """``rclpy.try_shutdown``, where the signal handler's own shutdown may have come first."""
    try:
        rclpy.try_shutdown()
    except RCLError:
        if rclpy.ok():
            raise


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Build the node with ``make_node`` and spin it until a signal or shutdown; 1 if it could
    not start (its weights or parameters are bad), else 0."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    retain_freed_memory()
    rclpy.init(args=args)
    # built before the node logs "ready": a signal from then on finds it
    executor = ResilientExecutor()
    try:
        node = make_node()
    except (WeightsError, ParameterException) as exc:
        rclpy.logging.get_logger("edgestereo").fatal(f"cannot start: {exc}")
        _shutdown()
        return 1
    except KeyboardInterrupt:
        _shutdown()
        return 0
    try:
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down before the executor's first wait: a clean stop
    finally:
        executor.shutdown()
        node.destroy_node()
        _shutdown()
    return 0


def main(args: list[str] | None = None) -> int:
    return spin_node(EdgeStereoNode, args)


if __name__ == "__main__":
    sys.exit(main())
