# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench --e2e``: the plain node (``python -m edgestereo_ros.ros.node``) in a
child process over loopback DDS, fed ``--rate`` pairs/s and timed from a subscriber; the
node's stage times come from its own ``/diagnostics`` (bench/README.md, "End to end")."""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from ...stereo.options import PredictorOptions, predictor_options
from ..node_process import (
    node_command,
    predictor_parameters,
    running_node,
    wait_for_node,
    wait_until_ready,
)
from .cpu import cpu_shares, node_threads, thread_cpu_seconds
from .harness import JPEG_QUALITY, PairFeeder, isolated_dds, node_weights, spinning_peer
from .inputs import parse_size
from .machine import machine_info
from .report import RANDOM_INIT, stats
from .stages import node_timing

__all__ = ["add_arguments", "e2e_bench", "node_parameters"]

START_TIMEOUT_S = 180.0  # loading, and the first trace of a large network on a busy machine
SETTLE_S = 2.0  # after the feeder stops: the pair in flight finishes, no new drops


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The e2e run's own flags (the node's network: ``add_predictor_arguments``); ``--rate``
    and ``--e2e-size`` serve the soak too."""
    group = parser.add_argument_group("end to end (--e2e; --rate and --e2e-size: --soak too)")
    group.add_argument(
        "--e2e", action="store_true", help="time the node end to end over loopback DDS instead"
    )
    group.add_argument(
        "--duration", type=float, default=20.0, metavar="S", help="measured seconds (default 20)"
    )
    group.add_argument(
        "--e2e-warmup",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds fed before measuring (default 5)",
    )
    group.add_argument(
        "--rate", type=float, default=30.0, metavar="HZ", help="input pair rate (default 30)"
    )
    group.add_argument(
        "--e2e-size",
        type=parse_size,
        default=(640, 480),
        metavar="WxH",
        help="rgb8 input size (default 640x480)",
    )
    group.add_argument(
        "--e2e-target-rate",
        type=float,
        default=0.0,
        metavar="HZ",
        help="the node's target_rate_hz (default 0.0 = off)",
    )
    group.add_argument(
        "--input-qos",
        choices=("reliable", "sensor_data"),
        default="reliable",
        help="QoS of the fed topics (default reliable)",
    )
    group.add_argument(
        "--e2e-transport",
        choices=("raw", "compressed"),
        default="raw",
        help="raw rgb8 Images, or CompressedImage jpeg (quality 95, compressed_image_transport's "
        "default) on image_rect/compressed with the node's image_transport compressed (default "
        "raw)",
    )
    group.add_argument(
        "--e2e-rectify",
        action="store_true",
        help="the pairs go on image_raw with a distorting camera_info (plumb_bob) and the node "
        "runs with rectify true",
    )
    group.add_argument(
        "--e2e-points",
        choices=("padded", "packed"),
        help="the node also publishes points2 (publish_points, max_disparity_spread 2), 32-byte "
        "padded or 16-byte packed points (avoid_point_cloud_padding), and the bench subscribes "
        "to it",
    )
    group.add_argument(
        "--e2e-min-confidence",
        type=float,
        default=0.0,
        metavar="C",
        help="the node's min_confidence, so that it computes the confidence on every pair "
        "(default 0.0 = off)",
    )
    group.add_argument(
        "--e2e-sgbm-fusion",
        action="store_true",
        help="the node's sgbm_fusion on: SGBM's confident pixels over the network's disparity",
    )


def node_parameters(args: argparse.Namespace, options: PredictorOptions) -> list[str]:
    """The node's ``-p`` arguments: the predictor options, then the e2e run's inputs."""
    values = {
        "image_transport": args.e2e_transport,
        "rectify": str(args.e2e_rectify).lower(),
        "target_rate_hz": float(args.e2e_target_rate),
        "min_confidence": float(args.e2e_min_confidence),
        "sgbm_fusion": str(args.e2e_sgbm_fusion).lower(),
    }
    if args.e2e_points:
        values |= {
            "publish_points": "true",
            "max_disparity_spread": 2.0,
            "avoid_point_cloud_padding": str(args.e2e_points == "packed").lower(),
        }
    extra = [arg for name, value in values.items() for arg in ("-p", f"{name}:={value}")]
    return predictor_parameters(options) + extra


def _diagnostic(report: dict, key: str) -> str:
    if key not in report:
        raise RuntimeError(
            f"the node's /diagnostics has no '{key}' value; it reports: {', '.join(report)}"
        )
    return report[key]


def _cpu(pid: int) -> dict:
    return {"node": thread_cpu_seconds(pid), "bench": thread_cpu_seconds(os.getpid())}


def _measure(args: argparse.Namespace, peer: PairFeeder, child, log_path: Path) -> dict:
    """Find the node's threads once it is ready, warm up, then measure between two diagnostics
    reports; returns the window, both reports, the CPU times and the threads."""

    def wait(predicate, timeout_s: float, what: str) -> None:
        wait_for_node(child, log_path, predicate, timeout_s, what)

    def next_report() -> dict:
        count = len(peer.reports)
        wait(lambda: len(peer.reports) > count, 10.0, "waiting for the node's /diagnostics")
        return peer.reports[-1]

    wait(peer.connected, START_TIMEOUT_S, "waiting for the node to match the bench's topics")
    wait_until_ready(child, log_path, START_TIMEOUT_S)
    next_report()
    threads = node_threads(child.pid)
    peer.start()
    time.sleep(args.e2e_warmup)
    wait(lambda: peer.outputs, 120.0, "waiting for the first disparity")
    first = next_report()
    start_ns, cpu_start = time.time_ns(), _cpu(child.pid)
    time.sleep(args.duration)
    end_ns, cpu_end = time.time_ns(), _cpu(child.pid)
    peer.stop()
    time.sleep(SETTLE_S)
    return {
        "start_ns": start_ns,
        "end_ns": end_ns,
        "first": first,
        "last": next_report(),
        "cpu": (cpu_start, cpu_end),
        "threads": threads,
    }


def _check(args: argparse.Namespace) -> None:
    if args.duration <= 0 or args.rate <= 0 or args.e2e_warmup < 0:
        raise ValueError(
            f"--duration and --rate must be > 0 and --e2e-warmup >= 0, got {args.duration}, "
            f"{args.rate}, {args.e2e_warmup}"
        )


def e2e_bench(args: argparse.Namespace) -> dict:
    """The node in a child process over loopback DDS, fed ``--rate`` pairs/s;
    returns the JSON report."""
    _check(args)
    options = predictor_options(args)
    machine = machine_info(options.threads or 0)  # 0 until the node's /diagnostics tells its own
    with isolated_dds() as domain, tempfile.TemporaryDirectory(prefix="edgestereo_bench_") as tmp:
        weights, label = node_weights(Path(options.weights) if options.weights else None, Path(tmp))
        options = replace(options, weights=weights)
        log_path = Path(tmp) / "node.log"

        def make_peer(context) -> PairFeeder:
            return PairFeeder(
                context,
                args.e2e_size,
                args.input_qos,
                args.rate,
                args.e2e_points is not None,
                args.e2e_transport == "compressed",
                args.e2e_rectify,
            )

        command = node_command(node_parameters(args, options))
        with running_node(command, log_path) as child, spinning_peer(domain, make_peer) as peer:
            window = _measure(args, peer, child, log_path)
    return _report(args, options, label, domain, machine, peer, window)


def _config(args, options: PredictorOptions, label: str, domain: int, last: dict) -> dict:
    """What ran: the inputs, and the node's settings (threads and workers as it reports them)."""
    from ...ros.qos import fastdds_profile_path

    return {
        "size": list(args.e2e_size),
        "encoding": "rgb8" if args.e2e_transport == "raw" else f"jpeg (quality {JPEG_QUALITY})",
        "rate_hz": args.rate,
        "warmup_s": args.e2e_warmup,
        "weights": label,
        "random_init": label == RANDOM_INIT,
        "threads": int(_diagnostic(last, "threads")),
        "inference_workers": int(_diagnostic(last, "inference workers")),
        "input_qos": args.input_qos,
        "backend": options.backend,
        "inference_scale": options.inference_scale,
        "points2": args.e2e_points,
        "rectify": args.e2e_rectify,
        "camera_refinement": options.camera_refinement,
        "step_median": options.step_median,
        "step_median_weighting": options.step_median_weighting,
        "target_rate_hz": args.e2e_target_rate,
        "min_confidence": args.e2e_min_confidence,
        "sgbm_fusion": args.e2e_sgbm_fusion,
        "ros_domain_id": domain,
        "fastdds_profile": fastdds_profile_path().name,
        "rmw": os.environ.get("RMW_IMPLEMENTATION", "default (rmw_fastrtps_cpp)"),
    }


def _interval_stats(stamps_ns: list[int]) -> dict:
    """Statistics of the gaps between consecutive output stamps, with their coefficient of
    variation (std / mean: 0 for evenly spread outputs)."""
    import numpy as np

    gaps = np.diff(np.asarray(stamps_ns, dtype=np.int64)) / 1e6
    return {**stats(list(gaps)), "cv": float(gaps.std() / gaps.mean())}


def _outputs_report(args, peer: PairFeeder, window: dict, seconds: float) -> dict:
    """What the bench saw: pairs sent and disparities back in the window, their latency and
    spacing, and points2."""

    def in_window(stamp: int) -> bool:
        return window["start_ns"] <= stamp < window["end_ns"]

    sent = [stamp for stamp in peer.sent if in_window(stamp)]
    outputs = [(stamp, received) for stamp, received in peer.outputs if in_window(stamp)]
    points = sum(1 for stamp in peer.points if in_window(stamp)) / seconds
    latencies = [(received - stamp) / 1e6 for stamp, received in outputs]
    return {
        "pairs_sent": len(sent),
        "outputs": len(outputs),
        "not_published": len(sent) - len(outputs),
        "input_rate_hz": len(sent) / seconds,
        "output_rate_hz": len(outputs) / seconds,
        "points_rate_hz": points if args.e2e_points else None,
        "latency_ms": stats(latencies) if outputs else None,
        "output_interval_ms": _interval_stats([stamp for stamp, _ in outputs])
        if len(outputs) > 2
        else None,
    }


def _report(args, options, label: str, domain: int, machine: dict, peer, window: dict) -> dict:
    first, last = window["first"], window["last"]
    seconds = (window["end_ns"] - window["start_ns"]) / 1e9
    config = _config(args, options, label, domain, last)
    config["duration_s"] = seconds
    machine["torch_threads"] = config["threads"]
    dropped = int(_diagnostic(last, "dropped pairs")) - int(_diagnostic(first, "dropped pairs"))
    return {
        "machine": machine,
        "config": config,
        **_outputs_report(args, peer, window, seconds),
        "dropped_pairs": dropped,
        "node_timing": node_timing(first, last),
        "cpu_share": cpu_shares(*window["cpu"], seconds, window["threads"]),
        "diagnostics": last,
    }
