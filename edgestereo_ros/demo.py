"""``python -m edgestereo_ros.demo --out DIR``: the Motorcycle pair through the real node over DDS.

Starts ``edgestereo_node`` as its own process (loopback discovery, the shipped Fast DDS
profile), publishes the pair of ``skimage.data.stereo_motorcycle()`` (Middlebury 2014,
1/4 size) with its calibration, writes the colorized disparity and the edge map as PNGs
and prints the latency. Exits non-zero, saying why, when the node cannot start.
"""
from __future__ import annotations

import argparse
import array
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image
from stereo_msgs.msg import DisparityImage

from .evaluation.metrics import disparity_metrics
from .qos import fastdds_profile_path
from .visualize import colorize_disparity, edge_to_png

__all__ = ["main", "MOTORCYCLE"]

NAMESPACE = "/edgestereo_demo"
# skimage.data.stereo_motorcycle(): calibration of the 1/4-size images (from its docstring).
MOTORCYCLE = {"f": 994.978, "cx": 311.193, "cy": 254.877, "doffs": 31.086, "baseline_m": 0.193001}


class NodeProcess:
    """``edgestereo_node`` in a child process; its output is kept to explain a failure."""

    def __init__(self, weights: str, env: dict) -> None:
        command = [sys.executable, "-m", "edgestereo_ros.node", "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", "input_qos:=reliable"]
        if weights:  # rcl cannot parse an empty override; '' is the default anyway
            command += ["-p", f"weights:={weights}"]
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.process.stdout), daemon=True)
        self._reader.start()

    def wait_ready(self, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.process.poll() is None:
            if any("ready:" in line for line in list(self.lines)):
                return True
            time.sleep(0.05)
        return False

    def error(self) -> str:
        self._reader.join(timeout=5)
        return "".join(self.lines).strip() or f"exit status {self.process.returncode}"

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)  # the node's clean shutdown
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()


def _camera_infos(height: int, width: int) -> list[CameraInfo]:
    m = MOTORCYCLE
    infos = []
    for cx, tx in ((m["cx"], 0.0), (m["cx"] + m["doffs"], -m["f"] * m["baseline_m"])):
        info = CameraInfo(height=height, width=width, distortion_model="plumb_bob", d=[0.0] * 5)
        info.k = [m["f"], 0.0, cx, 0.0, m["f"], m["cy"], 0.0, 0.0, 1.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [m["f"], 0.0, cx, tx, 0.0, m["f"], m["cy"], 0.0, 0.0, 0.0, 1.0, 0.0]
        infos.append(info)
    return infos


def _rgb8(pixels: np.ndarray, stamp, frame_id: str) -> Image:
    msg = Image(height=pixels.shape[0], width=pixels.shape[1], encoding="rgb8", step=pixels.shape[1] * 3)
    msg.header.stamp, msg.header.frame_id = stamp, frame_id
    data = array.array("B")
    data.frombytes(np.ascontiguousarray(pixels).tobytes())
    msg.data = data
    return msg


def _keep_status(got: dict, array_msg: DiagnosticArray) -> None:
    for status in array_msg.status:
        if status.name == "edgestereo: edgestereo":
            got["diagnostics"] = {kv.key: kv.value for kv in status.values}


def replay(left: np.ndarray, right: np.ndarray, repeat: int, timeout: float) -> tuple[np.ndarray, np.ndarray, list[float], dict]:
    """Publish the pair ``repeat`` times, each after the previous result came back.

    Returns the last disparity and edge maps, the end-to-end latencies (ms, publish to
    receipt) and the node's last diagnostics values.
    """
    rclpy.init()
    node = rclpy.create_node("edgestereo_demo_player", namespace=NAMESPACE)
    qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(Image, t, qos) for t in ("left/image_rect", "right/image_rect")]
    info_pubs = [node.create_publisher(CameraInfo, t, qos) for t in ("left/camera_info", "right/camera_info")]
    got: dict = {}
    subs = [
        node.create_subscription(DisparityImage, "disparity", lambda m: got.__setitem__("disparity", (time.time_ns(), m)), qos),
        node.create_subscription(Image, "edge", lambda m: got.__setitem__("edge", m), qos),
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: _keep_status(got, m), 10),
    ]
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin_until(done, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {what} within {timeout:.0f} s")
            executor.spin_once(timeout_sec=0.05)

    try:
        spin_until(lambda: all(p.get_subscription_count() for p in pubs + info_pubs) and all(s.get_publisher_count() for s in subs[:2]),
                   f"connection to the node's topics in {NAMESPACE}")
        for pub, info in zip(info_pubs, _camera_infos(*left.shape[:2])):
            pub.publish(info)
        latencies = []
        for _ in range(repeat):
            got.pop("disparity", None)
            got.pop("edge", None)
            now = time.time_ns()
            stamp = node.get_clock().now().to_msg()
            pubs[0].publish(_rgb8(left, stamp, "motorcycle_left"))
            pubs[1].publish(_rgb8(right, stamp, "motorcycle_right"))
            spin_until(lambda: "disparity" in got and "edge" in got, "disparity and edge maps")
            received_ns, disparity = got["disparity"]
            latencies.append((received_ns - now) / 1e6)
        spin_until(lambda: got.get("diagnostics", {}).get("pairs published") == str(repeat), "diagnostics report of every pair")
        values = got["diagnostics"]
        disp = np.frombuffer(disparity.image.data, np.float32).reshape(disparity.image.height, disparity.image.width)
        edge_msg = got["edge"]
        edge = np.frombuffer(edge_msg.data, np.float32).reshape(edge_msg.height, edge_msg.width)
        return disp.copy(), edge.copy(), latencies, values
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m edgestereo_ros.demo", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="directory for disparity.png and edge.png")
    parser.add_argument("--weights", default="", help="weights file; default: the weights shipped in the package")
    parser.add_argument("--repeat", type=int, default=5, help="times the pair is sent (the first includes warm-up)")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds to wait for the node at each step")
    args = parser.parse_args(argv)

    from skimage.data import stereo_motorcycle  # scikit-image is needed by the demo only

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(fastdds_profile_path()))
    left, right, ground_truth = stereo_motorcycle()
    node = NodeProcess(args.weights, dict(os.environ))
    try:
        if not node.wait_ready(args.timeout):
            print(f"demo: the edgestereo node did not start (--weights FILE selects other weights):\n{node.error()}", file=sys.stderr)
            return 1
        disp, edge, latencies, values = replay(left, right, args.repeat, args.timeout)
    except TimeoutError as exc:
        print(f"demo: {exc}; node output:\n{node.error()}", file=sys.stderr)
        return 1
    finally:
        node.stop()

    args.out.mkdir(parents=True, exist_ok=True)
    pixel_disp = disp - MOTORCYCLE["doffs"]  # back to image-pixel disparity, the ground truth's convention
    cv2.imwrite(str(args.out / "disparity.png"), cv2.cvtColor(colorize_disparity(pixel_disp), cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(args.out / "edge.png"), edge_to_png(edge))
    steady = latencies[1:] or latencies
    print(f"Motorcycle (Middlebury 2014, {left.shape[1]}x{left.shape[0]}) through {NAMESPACE}/edgestereo over loopback DDS, "
          f"model {values['model']} at {values['inference size']}, {values['threads']} threads")
    print(f"latency, publish to receipt: first {latencies[0]:.0f} ms, then median {np.median(steady):.0f} ms over {len(steady)} pairs; "
          f"node inference mean {values['inference ms mean']} ms (/diagnostics window, the first pair's tracing included)")
    print(f"disparity {float(disp.min()):.1f}..{float(disp.max()):.1f} px as DisparityImage (pixel disparity + {MOTORCYCLE['doffs']} px, "
          f"cx_right - cx_left, so that Z = f*T/d)")
    accuracy = disparity_metrics(pixel_disp, ground_truth)
    print(f"accuracy against the Middlebury ground truth ({accuracy.valid_pixels} valid pixels): EPE {accuracy.epe:.2f} px, "
          f"bad-1 {accuracy.bad1:.1f} %, bad-3 {accuracy.bad3:.1f} %; `edgestereo eval` compares with StereoSGBM")
    print(f"wrote {args.out / 'disparity.png'} and {args.out / 'edge.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
