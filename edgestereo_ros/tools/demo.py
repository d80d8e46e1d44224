# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The Motorcycle pair through the real node over DDS: ``make demo``.

``python -m edgestereo_ros.tools.demo --out DIR``; the network flags of ``edgestereo bag``
(``--weights``, ``--backend``, ``--inference-scale``, ``--no-camera-refinement``,
``--no-step-median``, ``--threads``, ``--workers``) become the node's parameters.

Starts ``edgestereo_node`` as its own process (loopback discovery, the shipped Fast DDS
profile), publishes the pair of ``skimage.data.stereo_motorcycle()`` (Middlebury 2014,
1/4 size) with its calibration, writes the colorized disparity and the edge map as PNGs
and prints the latency and the accuracy. Then it sets ``max_disparity_spread`` on the running
node, sends the pair once more and writes the node's ``points2`` as a PLY file, with a view of
the cloud from aside before and after. Exits non-zero, saying why, when the node cannot start.
"""

from __future__ import annotations

import argparse
import array
import os
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from stereo_msgs.msg import DisparityImage

from ..data.loaders import MOTORCYCLE_CALIB
from ..evaluation.metrics import disparity_metrics
from ..ros.pointcloud import cloud_arrays
from ..ros.qos import fastdds_profile_path
from ..stereo.options import PredictorOptions, add_predictor_arguments, predictor_options
from ..stereo.reprojection import write_ply
from .node_process import (
    log_tail,
    node_command,
    predictor_parameters,
    running_node,
    wait_until_ready,
)
from .visualize import colorize_disparity, edge_to_png, render_points

__all__ = ["main"]

NAMESPACE = "/edgestereo_demo"
# max_disparity_spread of the last pair: chosen on held-out synthetic scenes
# (bench/sparse_accuracy.py)
SPREAD_PX = 2.0
VIEW_YAW_DEG = 40.0  # the cloud seen from the left of the camera


def _node_arguments(options: PredictorOptions) -> list[str]:
    """The demo node's ROS arguments: its namespace, reliable inputs, points2 on, and the
    network as the predictor flags said."""
    return [
        "-r",
        f"__ns:={NAMESPACE}",
        "-p",
        "input_qos:=reliable",
        "-p",
        "publish_points:=true",
        *predictor_parameters(options),
    ]


def _camera_infos(height: int, width: int) -> list[CameraInfo]:
    """Rectified CameraInfos of the pair from MOTORCYCLE_CALIB (right P[3] = -f * baseline in m)."""
    infos = []
    f, baseline_m = MOTORCYCLE_CALIB.cam0[0, 0], MOTORCYCLE_CALIB.baseline / 1000.0
    for k, tx in ((MOTORCYCLE_CALIB.cam0, 0.0), (MOTORCYCLE_CALIB.cam1, -f * baseline_m)):
        info = CameraInfo(height=height, width=width, distortion_model="plumb_bob", d=[0.0] * 5)
        info.k = [float(v) for v in k.ravel()]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [
            float(k[0, 0]),
            0.0,
            float(k[0, 2]),
            tx,
            0.0,
            float(k[1, 1]),
            float(k[1, 2]),
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        ]
        infos.append(info)
    return infos


def _rgb8(pixels: np.ndarray, stamp, frame_id: str) -> Image:
    msg = Image(
        height=pixels.shape[0], width=pixels.shape[1], encoding="rgb8", step=pixels.shape[1] * 3
    )
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    data = array.array("B")
    data.frombytes(np.ascontiguousarray(pixels).tobytes())
    msg.data = data
    return msg


def _keep_status(got: dict, array_msg: DiagnosticArray) -> None:
    for status in array_msg.status:
        if status.name == "edgestereo: edgestereo":
            got["diagnostics"] = {kv.key: kv.value for kv in status.values}


def _disparity_array(msg: DisparityImage) -> np.ndarray:
    return (
        np.frombuffer(msg.image.data, np.float32).reshape(msg.image.height, msg.image.width).copy()
    )


class _Player:
    """A peer of the node in ``NAMESPACE``: publishes the pair and its camera_infos, keeps the
    latest disparity, edge, points2 and /diagnostics values it receives."""

    OUTPUTS = ("disparity", "edge", "points2")

    def __init__(self, left: np.ndarray, right: np.ndarray, timeout: float) -> None:
        self.left, self.right, self.timeout = left, right, timeout
        self.node = rclpy.create_node("edgestereo_demo_player", namespace=NAMESPACE)
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = [
            self.node.create_publisher(Image, topic, qos)
            for topic in ("left/image_rect", "right/image_rect")
        ]
        self.info_pubs = [
            self.node.create_publisher(CameraInfo, topic, qos)
            for topic in ("left/camera_info", "right/camera_info")
        ]
        self.infos = _camera_infos(*left.shape[:2])
        self.got: dict = {}
        self.subs = [
            self.node.create_subscription(DisparityImage, "disparity", self._on_disparity, qos),
            self.node.create_subscription(Image, "edge", self._keeper("edge"), qos),
            self.node.create_subscription(PointCloud2, "points2", self._keeper("points2"), qos),
            self.node.create_subscription(
                DiagnosticArray, "/diagnostics", lambda m: _keep_status(self.got, m), 10
            ),
        ]
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def _on_disparity(self, msg: DisparityImage) -> None:
        self.got["disparity"] = (time.time_ns(), msg)

    def _keeper(self, key: str):
        return lambda msg: self.got.__setitem__(key, msg)

    def spin_until(self, done, what: str) -> None:
        deadline = time.monotonic() + self.timeout
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {what} within {self.timeout:.0f} s")
            self.executor.spin_once(timeout_sec=0.05)

    def connect(self) -> None:
        """Wait until the node subscribes to the inputs and publishes the outputs."""
        self.spin_until(
            lambda: (
                all(p.get_subscription_count() for p in self.pubs + self.info_pubs)
                and all(s.get_publisher_count() for s in self.subs[:3])
            ),
            f"connection to the node's topics in {NAMESPACE}",
        )
        for pub, info in zip(self.info_pubs, self.infos):
            pub.publish(info)

    def send_pair(self) -> float:
        """One pair out, its disparity, edge and points2 back; returns ms from publish to the
        disparity."""
        for key in self.OUTPUTS:
            self.got.pop(key, None)
        now = time.time_ns()
        stamp = self.node.get_clock().now().to_msg()
        for pub, info in zip(self.info_pubs, self.infos):
            info.header.stamp = stamp
            pub.publish(info)
        self.pubs[0].publish(_rgb8(self.left, stamp, "motorcycle_left"))
        self.pubs[1].publish(_rgb8(self.right, stamp, "motorcycle_right"))
        self.spin_until(
            lambda: all(k in self.got for k in self.OUTPUTS), "disparity, edge, points2"
        )
        return (self.got["disparity"][0] - now) / 1e6

    def set_spread(self, spread_px: float) -> None:
        """``max_disparity_spread`` on the running node, through its parameter services."""
        client = AsyncParameterClient(self.node, f"{NAMESPACE}/edgestereo")
        if not client.wait_for_services(timeout_sec=self.timeout):
            raise TimeoutError(
                f"no parameter services of {NAMESPACE}/edgestereo within {self.timeout:.0f} s"
            )
        future = client.set_parameters([Parameter("max_disparity_spread", value=spread_px)])
        self.spin_until(future.done, "answer to setting max_disparity_spread")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _edge_array(msg: Image) -> np.ndarray:
    return np.frombuffer(msg.data, np.float32).reshape(msg.height, msg.width).copy()


def replay(left: np.ndarray, right: np.ndarray, repeat: int, timeout: float) -> dict:
    """Publish the pair ``repeat`` times, each after the previous result came back, then once
    more with ``max_disparity_spread`` set on the node.

    Returns ``disparity``, ``edge``, ``latencies`` (ms, publish to receipt), ``diagnostics``
    (the node's values after the dense rounds), ``cloud`` (points2 of the last dense round) and
    ``marked``: the disparity and points2 of the last pair.
    """
    rclpy.init()
    player = _Player(left, right, timeout)
    got = player.got
    try:
        player.connect()
        latencies = [player.send_pair() for _ in range(repeat)]
        player.spin_until(
            lambda: got.get("diagnostics", {}).get("pairs published") == str(repeat),
            "diagnostics report of every pair",
        )
        result = {
            "disparity": _disparity_array(got["disparity"][1]),
            "latencies": latencies,
            "diagnostics": got["diagnostics"],
            "edge": _edge_array(got["edge"]),
            "cloud": got["points2"],
        }
        player.set_spread(SPREAD_PX)
        player.send_pair()
        marked = got["disparity"][1]
        result["marked"] = (_disparity_array(marked), got["points2"], marked.min_disparity)
        return result
    finally:
        player.close()
        rclpy.try_shutdown()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m edgestereo_ros.tools.demo", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="directory for disparity.png and edge.png"
    )
    add_predictor_arguments(parser)
    parser.add_argument(
        "--repeat", type=int, default=5, help="times the pair is sent (the first includes warm-up)"
    )
    parser.add_argument(
        "--timeout", type=float, default=120.0, help="seconds to wait for the node at each step"
    )
    return parser


def _through_node(args: argparse.Namespace, left: np.ndarray, right: np.ndarray) -> dict | None:
    """The node started as the predictor flags say, ``replay``ed to, and stopped; None (said
    why on stderr) where it did not start or did not answer."""
    with tempfile.TemporaryDirectory(prefix="edgestereo_demo_") as tmp:
        log_path = Path(tmp) / "node.log"
        command = node_command(_node_arguments(predictor_options(args)))
        with running_node(command, log_path) as child:
            try:
                wait_until_ready(child, log_path, args.timeout)
            except RuntimeError as exc:
                print(
                    "demo: the edgestereo node did not start (--weights FILE selects other "
                    f"weights): {exc}",
                    file=sys.stderr,
                )
                return None
            try:
                return replay(left, right, args.repeat, args.timeout)
            except TimeoutError as exc:
                print(f"demo: {exc}; node output:\n{log_tail(log_path)}", file=sys.stderr)
                return None


def _write_files(out: Path, result: dict, pixel_disp: np.ndarray) -> int:
    """disparity.png, edge.png, points.ply (the last pair's cloud) and points.png (both clouds
    seen from aside); returns the points written."""
    out.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(
        str(out / "disparity.png"), cv2.cvtColor(colorize_disparity(pixel_disp), cv2.COLOR_RGB2BGR)
    )
    cv2.imwrite(str(out / "edge.png"), edge_to_png(result["edge"]))
    points, colors = cloud_arrays(result["marked"][1])
    written = write_ply(out / "points.ply", points, colors)
    views = [
        render_points(*cloud, MOTORCYCLE_CALIB.cam0[0, 0], VIEW_YAW_DEG, pixel_disp.shape)
        for cloud in (cloud_arrays(result["cloud"]), (points, colors))
    ]
    cv2.imwrite(
        str(out / "points.png"), cv2.cvtColor(np.concatenate(views, axis=1), cv2.COLOR_RGB2BGR)
    )
    return written


def _print_speed(result: dict, shape: tuple[int, ...]) -> None:
    latencies, values = result["latencies"], result["diagnostics"]
    steady = latencies[1:] or latencies
    print(
        f"Motorcycle (Middlebury 2014, {shape[1]}x{shape[0]}) through "
        f"{NAMESPACE}/edgestereo over loopback DDS, model {values['model']} at "
        f"{values['inference size']}, {values['threads']} threads"
    )
    print(
        f"latency, publish to receipt: first {latencies[0]:.0f} ms, then median "
        f"{np.median(steady):.0f} ms over {len(steady)} pairs; node inference mean "
        f"{values['inference ms mean']} ms (/diagnostics window, the first pair's tracing "
        "included)"
    )


def _print_accuracy(result: dict, pixel_disp: np.ndarray, ground_truth: np.ndarray) -> None:
    disp = result["disparity"]
    print(
        f"disparity {float(disp.min()):.1f}..{float(disp.max()):.1f} px as DisparityImage (pixel "
        f"disparity + {MOTORCYCLE_CALIB.doffs} px, cx_right - cx_left, so that Z = f*T/d)"
    )
    accuracy = disparity_metrics(pixel_disp, ground_truth)
    print(
        f"accuracy against the Middlebury ground truth ({accuracy.valid_pixels} valid pixels): "
        f"EPE {accuracy.epe:.2f} px, bad-1 {accuracy.bad1:.1f} %, bad-3 {accuracy.bad3:.1f} %; "
        "`edgestereo eval` compares with StereoSGBM"
    )


def _print_marked(result: dict, pixel_disp: np.ndarray, ground_truth: np.ndarray, written: int):
    marked_disp, _, min_disparity = result["marked"]
    kept = marked_disp >= min_disparity
    kept_accuracy = disparity_metrics(
        np.where(kept, pixel_disp, np.nan), np.where(kept, ground_truth, np.inf)
    )
    valid_gt = np.isfinite(ground_truth)
    print(
        f"with max_disparity_spread {SPREAD_PX:g} set on the running node: "
        f"{100.0 * (kept & valid_gt).sum() / valid_gt.sum():.1f} % of the ground-truth pixels "
        f"kept, EPE {kept_accuracy.epe:.2f} px, bad-3 {kept_accuracy.bad3:.1f} % on them; "
        f"{written} points in points2"
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    from skimage.data import stereo_motorcycle  # scikit-image is needed by the demo only

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(fastdds_profile_path()))
    left, right, ground_truth = stereo_motorcycle()
    result = _through_node(args, left, right)
    if result is None:
        return 1
    # back to image-pixel disparity, the ground truth's convention
    pixel_disp = result["disparity"] - MOTORCYCLE_CALIB.doffs
    written = _write_files(args.out, result, pixel_disp)
    _print_speed(result, left.shape)
    _print_accuracy(result, pixel_disp, ground_truth)
    _print_marked(result, pixel_disp, ground_truth, written)
    out = args.out
    print(
        f"wrote {out / 'disparity.png'}, {out / 'edge.png'}, {out / 'points.ply'} and "
        f"{out / 'points.png'} (the cloud from {VIEW_YAW_DEG:g} degrees aside: every pixel, then "
        "depth discontinuities marked)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
