"""``edgestereo bench``: latency and throughput against StereoSGBM_3WAY, measured in one run.

The default mode times ``StereoPredictor.predict`` (numpy in, numpy out) on the Middlebury
Motorcycle pair resized to each size, for every preset and backend, beside StereoSGBM_3WAY
and a float32 matmul on the same threads. ``--e2e`` runs the real node in a child process
over loopback DDS and times it from a subscriber. Every column is explained in bench/README.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Optional

import numpy as np

from .workers import describe_workers

__all__ = ["add_arguments", "run", "machine_info", "matmul_gflops", "predictor_bench", "e2e_bench"]

SIZES = "640x480,1242x375,1280x720"
PREDICTOR_THREADS = 2  # --threads of the predictor bench: the two cores of the reference machine
RANDOM_INIT = "random init (timing only)"
MOTORCYCLE_WIDTH = 741  # numDisparities 64 covers the pair at this width
SGBM_BLOCK_SIZE = 5
E2E_DOMAINS = (120, 230)  # ROS_DOMAIN_ID drawn from here, away from the tests' 1..100
PROFILED_RUNS = 3  # predict calls under torch.profiler for the time inside convolutions
RAW_DISTORTION = [-0.1, 0.02, 0.0, 0.0, 0.0]  # --e2e-rectify: plumb_bob k1, k2, p1, p2, k3
JPEG_QUALITY = 95  # --e2e-transport compressed: compressed_image_transport's default jpeg_quality
TARGETS = {
    "sgbm_ratio": 2.0,
    "matmul_share": 0.60,
    "rate_hz": 10.0,
    "latency_p95_ms": 150.0,
    "overhead_share": 0.10,
}


def parse_by(text: str, what: str) -> tuple[int, int]:
    """``AxB`` -> (A, B) for an argparse type; ``what`` says in the error what was expected."""
    try:
        first, second = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    return first, second


def parse_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` -> (width, height), as an argparse type."""
    width, height = parse_by(text, "a size WIDTHxHEIGHT such as 640x480")
    if width < 16 or height < 16:
        raise argparse.ArgumentTypeError(f"sizes must be at least 16x16, got {text!r}")
    return width, height


def _sizes(text: str) -> list[tuple[int, int]]:
    return [parse_size(part) for part in text.split(",") if part]


def _names(text: str) -> list[str]:
    return [part for part in text.split(",") if part]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .backends import BACKENDS, NODE_BACKENDS

    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="writes DIR/bench.md and DIR/bench.json (DIR/e2e.* with --e2e)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        metavar="N",
        help="torch and OpenCV threads (default 2); --e2e: the node's num_threads (default the "
        "node's own)",
    )
    parser.add_argument(
        "--weights",
        type=Path,
        metavar="FILE",
        help="weights for the preset stored in FILE (default: the shipped lite weights, else "
        "random init)",
    )
    parser.add_argument(
        "--sizes",
        type=_sizes,
        default=_sizes(SIZES),
        metavar="WxH,...",
        help=f"input sizes (default {SIZES})",
    )
    parser.add_argument(
        "--presets",
        type=_names,
        default=["lite", "paper"],
        metavar="P,...",
        help="network presets (default lite,paper)",
    )
    parser.add_argument(
        "--backends",
        type=_names,
        default=list(BACKENDS),
        metavar="B,...",
        help=f"backends (default all: {','.join(BACKENDS)})",
    )
    parser.add_argument(
        "--warmup", type=int, default=3, metavar="N", help="untimed runs before timing (default 3)"
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=20,
        metavar="N",
        help="timed runs per row, SGBM included (default 20)",
    )
    parser.add_argument(
        "--warmup-paper",
        type=int,
        default=1,
        metavar="N",
        help="warm-up runs for the paper preset (default 1)",
    )
    parser.add_argument(
        "--repeats-paper",
        type=int,
        default=3,
        metavar="N",
        help="timed runs for the paper preset (default 3)",
    )
    parser.add_argument(
        "--sgbm-disparities",
        type=int,
        default=0,
        metavar="N",
        help="SGBM numDisparities; 0 = 64 scaled with the width from 741 px (default)",
    )
    parser.add_argument(
        "--matmul-size",
        type=int,
        default=2048,
        metavar="N",
        help="N x N float32 torch.mm reference (default 2048)",
    )
    parser.add_argument(
        "--e2e", action="store_true", help="time the node end to end over loopback DDS instead"
    )
    parser.add_argument(
        "--soak",
        type=float,
        metavar="MINUTES",
        help="run the real node for MINUTES at --rate with malformed messages mixed in and one "
        "input outage; report outputs per minute, memory, rejections and recovery (writes "
        "DIR/soak.md and DIR/soak.json)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=20.0,
        metavar="S",
        help="--e2e: measured seconds (default 20)",
    )
    parser.add_argument(
        "--e2e-warmup",
        type=float,
        default=5.0,
        metavar="S",
        help="--e2e: seconds fed before measuring (default 5)",
    )
    parser.add_argument(
        "--rate", type=float, default=30.0, metavar="HZ", help="--e2e: input pair rate (default 30)"
    )
    parser.add_argument(
        "--e2e-size",
        type=parse_size,
        default=(640, 480),
        metavar="WxH",
        help="--e2e: rgb8 input size (default 640x480)",
    )
    parser.add_argument(
        "--e2e-backend",
        choices=NODE_BACKENDS,
        default=NODE_BACKENDS[0],
        help=f"--e2e: the node's backend parameter (default {NODE_BACKENDS[0]})",
    )
    parser.add_argument(
        "--e2e-workers",
        type=int,
        default=0,
        metavar="N",
        help="--e2e: the node's inference_workers (default 0 = the node's own: one per usable "
        "core, at most 4)",
    )
    parser.add_argument(
        "--e2e-scale",
        type=float,
        default=0.0,
        metavar="S",
        help="--e2e: the node's inference_scale (default 0.0 = the weights' own)",
    )
    parser.add_argument(
        "--e2e-target-rate",
        type=float,
        default=0.0,
        metavar="HZ",
        help="--e2e: the node's target_rate_hz (default 0.0 = off)",
    )
    parser.add_argument(
        "--e2e-no-refinement",
        action="store_true",
        help="--e2e: the node runs with camera_refinement false (the network's estimate "
        "upsampled: faster, less accurate)",
    )
    parser.add_argument(
        "--input-qos",
        choices=("reliable", "sensor_data"),
        default="reliable",
        help="--e2e: QoS of the fed topics (default reliable)",
    )
    parser.add_argument(
        "--e2e-transport",
        choices=("raw", "compressed"),
        default="raw",
        help="--e2e: raw rgb8 Images, or CompressedImage jpeg (quality 95, "
        "compressed_image_transport's default) on image_rect/compressed with the node's "
        "image_transport compressed (default raw)",
    )
    parser.add_argument(
        "--e2e-rectify",
        action="store_true",
        help="--e2e: the pairs go on image_raw with a distorting camera_info (plumb_bob) and the "
        "node runs with rectify true",
    )
    parser.add_argument(
        "--e2e-points",
        choices=("padded", "packed"),
        help="--e2e: the node also publishes points2 (publish_points, max_disparity_spread 2), "
        "32-byte padded or 16-byte packed points (avoid_point_cloud_padding), and the bench "
        "subscribes to it",
    )


def machine_info(threads: int) -> dict:
    """CPU, core counts and library versions: what a timing needs beside it."""
    import cv2
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            cpu = next(
                (line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")),
                cpu,
            )
    except OSError:
        pass
    return {
        "cpu_model": cpu,
        "logical_cores": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)),
        "torch_threads": threads,
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "load_average_1min": os.getloadavg()[0],
    }


def _stats(ms: list[float]) -> dict:
    values = np.asarray(ms, dtype=np.float64)
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "mean": float(values.mean()),
        "min": float(values.min()),
        "n": len(ms),
    }


def matmul_gflops(n: int = 2048, repeats: int = 10) -> float:
    """GFLOP/s of an n x n float32 torch.mm (2 n^3 FLOP) on torch's current threads, median run."""
    import torch

    a, b, out = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
    torch.mm(a, b, out=out)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b, out=out)
        times.append(time.perf_counter() - start)
    return 2.0 * n**3 / float(np.median(times)) / 1e9


def sgbm_disparities_for(width: int) -> int:
    """SGBM numDisparities for the Motorcycle pair resized to ``width``: 64 at 741 px,
    scaled with the width."""
    from .evaluation.sgbm import num_disparities_for

    return num_disparities_for(63 * width / MOTORCYCLE_WIDTH)


def motorcycle_pair(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The Middlebury 2014 Motorcycle pair (scikit-image, 741 x 500) resized to
    width x height, RGB uint8."""
    import cv2

    from .data.loaders import motorcycle

    sample = motorcycle()
    shrink = width <= sample["left"].shape[1] and height <= sample["left"].shape[0]
    interpolation = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return tuple(
        cv2.resize(sample[side], (width, height), interpolation=interpolation)
        for side in ("left", "right")
    )


def _networks(presets: list[str], weights: Optional[Path]) -> list[tuple[str, object, str]]:
    """(preset, eval model, weights label) per preset; presets without weights get random init."""
    import torch

    from .model import StereoPredictor, WeightsError, build_model, load_weights

    given = load_weights(weights)[0] if weights is not None else None
    if given is not None and given.config.preset not in presets:
        raise ValueError(
            f"--weights {weights} holds a '{given.config.preset}' network; expected one of "
            f"--presets {','.join(presets)}"
        )
    networks = []
    for preset in presets:
        if given is not None and given.config.preset == preset:
            networks.append((preset, given, Path(weights).name))
            continue
        if preset == "lite":
            try:
                shipped = StereoPredictor.from_pretrained()
                networks.append((preset, shipped.model, Path(shipped.source).name))
                continue
            except WeightsError:
                pass
        torch.manual_seed(0)
        networks.append((preset, build_model(preset).eval(), RANDOM_INIT))
    return networks


def _time_predictor(
    predictor, left: np.ndarray, right: np.ndarray, warmup: int, repeats: int
) -> tuple[list[float], list[float], float]:
    """Per-run ``predict`` ms and network-forward ms after ``warmup`` runs,
    and the first run's ms."""
    started: list[float] = []
    network_ms: list[float] = []
    hooks = (
        predictor.model.register_forward_pre_hook(lambda *_: started.append(time.perf_counter())),
        predictor.model.register_forward_hook(
            lambda *_: network_ms.append((time.perf_counter() - started[-1]) * 1e3)
        ),
    )
    total_ms = []
    try:
        for _ in range(warmup + repeats):
            start = time.perf_counter()
            predictor.predict(left, right)
            total_ms.append((time.perf_counter() - start) * 1e3)
    finally:
        for hook in hooks:
            hook.remove()
    return total_ms[warmup:], network_ms[warmup:], total_ms[0]


def _convolution_ms(predictor, left: np.ndarray, right: np.ndarray, runs: int) -> float:
    """Mean ms per pair spent inside the network's convolutions (``aten::_convolution``, layout
    reorders included), from ``runs`` profiled ``predict`` calls; eager and traced graphs alike."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(runs):
            predictor.predict(left, right)
    total_us = sum(
        event.cpu_time_total for event in prof.key_averages() if event.key == "aten::_convolution"
    )
    return total_us / 1e3 / runs


def _time_sgbm(
    left: np.ndarray, right: np.ndarray, num_disparities: int, warmup: int, repeats: int
) -> list[float]:
    from .evaluation.sgbm import SGBM

    sgbm = SGBM(num_disparities, SGBM_BLOCK_SIZE, fill=False)
    times = []
    for _ in range(warmup + repeats):
        start = time.perf_counter()
        sgbm(left, right)
        times.append((time.perf_counter() - start) * 1e3)
    return times[warmup:]


def _log(message: str) -> None:
    print(message, flush=True)


def predictor_bench(args: argparse.Namespace, log=_log) -> dict:
    """Every (size, preset, backend) row plus one SGBM row per size; returns the JSON report."""
    import cv2
    import torch

    from .backends import BACKENDS, make_predictor
    from .model.flops import gflops_by_op

    unknown = [b for b in args.backends if b not in BACKENDS]
    if unknown:
        raise ValueError(
            f"unknown --backends {','.join(unknown)}; expected some of {','.join(BACKENDS)}"
        )
    threads = args.threads or PREDICTOR_THREADS
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    report = {"machine": machine_info(threads), "matmul": {"size": args.matmul_size}, "rows": []}
    report["matmul"]["gflops_start"] = matmul_gflops(args.matmul_size)
    log(
        f"matmul {args.matmul_size}x{args.matmul_size} float32: "
        f"{report['matmul']['gflops_start']:.1f} GFLOP/s"
    )
    networks = _networks(args.presets, args.weights)
    gflops_cache: dict[tuple[str, tuple[int, int], tuple[int, int]], dict[str, float]] = {}
    for width, height in args.sizes:
        left, right = motorcycle_pair(width, height)
        disparities = args.sgbm_disparities or sgbm_disparities_for(width)
        sgbm_ms = _stats(_time_sgbm(left, right, disparities, min(args.warmup, 2), args.repeats))
        report["rows"].append(
            {
                "method": "StereoSGBM_3WAY",
                "backend": "opencv",
                "size": [width, height],
                "inference_size": [width, height],
                "weights": "",
                "num_disparities": disparities,
                "block_size": SGBM_BLOCK_SIZE,
                "latency_ms": sgbm_ms,
                "pairs_per_s": 1e3 / sgbm_ms["median"],
                "sgbm_ratio": 1.0,
            }
        )
        log(
            f"{width}x{height} StereoSGBM_3WAY ({disparities} disparities): "
            f"{sgbm_ms['median']:.1f} ms median"
        )
        for preset, model, weights_label in networks:
            warmup, repeats = (
                (args.warmup_paper, args.repeats_paper)
                if preset == "paper"
                else (args.warmup, args.repeats)
            )
            for backend in args.backends:
                row = {
                    "method": preset,
                    "backend": backend,
                    "size": [width, height],
                    "weights": weights_label,
                    "random_init": weights_label == RANDOM_INIT,
                }
                try:
                    predictor = make_predictor(backend, model, num_threads=threads)
                    inf_h, inf_w = predictor.inference_size(height, width)
                    key = (preset, (width, height), (inf_w, inf_h))
                    if key not in gflops_cache:
                        gflops_cache[key] = gflops_by_op(model, height, width, (inf_h, inf_w))
                    total, network, first = _time_predictor(predictor, left, right, warmup, repeats)
                    conv_ms = _convolution_ms(predictor, left, right, PROFILED_RUNS)
                except (RuntimeError, OSError, ValueError) as exc:
                    row["error"] = f"{type(exc).__name__}: {exc}"
                    report["rows"].append(row)
                    log(f"{width}x{height} {preset}/{backend}: failed: {row['error']}")
                    continue
                by_op = gflops_cache[key]
                gflop, conv_gflop = sum(by_op.values()), by_op.get("convolution", 0.0)
                row.update(
                    {
                        "inference_size": [inf_w, inf_h],
                        "warmup": warmup,
                        "first_ms": first,
                        "latency_ms": _stats(total),
                        "network_ms": _stats(network),
                        "pairs_per_s": 1e3 / float(np.median(total)),
                        "gflop": gflop,
                        "gflops_per_s": gflop / (float(np.median(network)) / 1e3),
                        "conv_gflop": conv_gflop,
                        "conv_ms": conv_ms,
                        "conv_gflops_per_s": conv_gflop / (conv_ms / 1e3),
                        "sgbm_ratio": float(np.median(total)) / sgbm_ms["median"],
                    }
                )
                report["rows"].append(row)
                log(
                    f"{width}x{height} {preset}/{backend}: {row['latency_ms']['median']:.1f} ms "
                    f"median, {row['sgbm_ratio']:.2f}x SGBM"
                )
    report["matmul"]["gflops_end"] = matmul_gflops(args.matmul_size)
    reference = max(report["matmul"]["gflops_start"], report["matmul"]["gflops_end"])
    report["matmul"]["gflops"] = reference
    for row in report["rows"]:
        if "gflops_per_s" in row:
            row["matmul_share"] = row["gflops_per_s"] / reference
            row["conv_matmul_share"] = row["conv_gflops_per_s"] / reference
    return report


def machine_line(machine: dict) -> str:
    return (
        f"{machine['cpu_model']}, {machine['usable_cores']} usable of {machine['logical_cores']} "
        f"logical cores, {machine['torch_threads']} threads; torch {machine['torch']}, OpenCV "
        f"{machine['opencv']}; load average {machine['load_average_1min']:.2f} at the start; "
        f"{machine['date']}"
    )


def _met(ok: bool) -> str:
    return "met" if ok else "not met"


def predictor_markdown(report: dict) -> str:
    matmul = report["matmul"]
    lines = [
        "# edgestereo bench: predictor",
        "",
        f"Machine: {machine_line(report['machine'])}.",
        "Input: Middlebury 2014 Motorcycle (scikit-image) resized to each size. StereoSGBM: "
        f"MODE_SGBM_3WAY, blockSize {SGBM_BLOCK_SIZE}, no hole filling, same threads.",
        f"Matmul reference ({matmul['size']}x{matmul['size']} float32 torch.mm): "
        f"{matmul['gflops_start']:.1f} GFLOP/s at the start, {matmul['gflops_end']:.1f} at the "
        "end; shares use the higher.",
        "",
        "| size | method | backend | weights | inference size | median ms | p95 ms | pairs/s | "
        "network ms | 1st ms | GFLOP | GFLOP/s | % matmul | conv ms | conv GFLOP/s | conv % "
        "matmul | x SGBM |",
        "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in report["rows"]:
        size = "{}x{}".format(*row["size"])
        if "error" in row:
            lines.append(
                f"| {size} | {row['method']} | {row['backend']} | {row['weights']} | failed: "
                f"{row['error']} |" + " |" * 12
            )
            continue
        method = (
            f"{row['method']} ({row['num_disparities']} disp)"
            if "num_disparities" in row
            else row["method"]
        )
        lat = row["latency_ms"]
        cells = [
            size,
            method,
            row["backend"],
            row["weights"] or "-",
            "{}x{}".format(*row["inference_size"]),
            f"{lat['median']:.1f}",
            f"{lat['p95']:.1f}",
            f"{row['pairs_per_s']:.2f}",
        ]
        if "network_ms" in row:
            cells += [
                f"{row['network_ms']['median']:.1f}",
                f"{row['first_ms']:.0f}",
                f"{row['gflop']:.2f}",
                f"{row['gflops_per_s']:.1f}",
                f"{row['matmul_share']:.0%}",
            ]
            cells += [
                f"{row['conv_ms']:.1f}",
                f"{row['conv_gflops_per_s']:.1f}",
                f"{row['conv_matmul_share']:.0%}",
            ]
        else:
            cells += ["-"] * 8
        lines.append("| " + " | ".join(cells + [f"{row['sgbm_ratio']:.2f}"]) + " |")
    if any(row.get("random_init") for row in report["rows"]):
        lines += [
            "",
            f"Rows marked '{RANDOM_INIT}' ran untrained weights: the timing is valid, the maps "
            "are not.",
        ]
    targets = [
        row
        for row in report["rows"]
        if row["method"] == "lite" and row["size"] == [640, 480] and "error" not in row
    ]
    if targets:
        lines += ["", "## Targets (issue 5, lite at 640x480)", ""]
        for row in targets:
            lines.append(
                f"- {row['backend']}: {row['sgbm_ratio']:.2f}x StereoSGBM_3WAY's time (target <= "
                f"{TARGETS['sgbm_ratio']:g}x: "
                f"{_met(row['sgbm_ratio'] <= TARGETS['sgbm_ratio'])}); convolutions at "
                f"{row['conv_matmul_share']:.0%} of the matmul GFLOP/s (target >= "
                f"{TARGETS['matmul_share']:.0%}: "
                f"{_met(row['conv_matmul_share'] >= TARGETS['matmul_share'])}); the whole network "
                f"at {row['matmul_share']:.0%}"
            )
    return "\n".join(lines) + "\n"


def _write(out: Path, name: str, report: dict, markdown: str) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    (out / f"{name}.md").write_text(markdown, encoding="utf-8")
    return out / f"{name}.md", out / f"{name}.json"


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _serve_node(stats_path: Path, ros_args: list[str]) -> int:
    """The ``--e2e`` child: the node's own ``main``, timed around receiving,
    inference and publishing."""
    from . import node as node_module

    base = node_module.EdgeStereoNode
    for hook in ("_on_image", "_process", "_publish", "_run_worker"):
        if not callable(getattr(base, hook, None)):
            raise RuntimeError(
                f"edgestereo_ros.node.EdgeStereoNode has no {hook}(): the e2e bench times the "
                "node around it"
            )
    # [stamp ns, ms]
    records: dict[str, list] = {"receive": [], "inference": [], "process": [], "publish": []}
    # the executor spins on this thread
    records["threads"] = {"executor": [threading.get_native_id()], "inference workers": []}
    pair = threading.local()  # the stamp each inference thread is working on

    class TimedNode(base):
        def __init__(self, **kwargs) -> None:
            super().__init__(**kwargs)
            predict = self.predictor.predict

            def timed_predict(left, right):
                start = time.perf_counter()
                result = predict(left, right)
                records["inference"].append((pair.stamp, (time.perf_counter() - start) * 1e3))
                return result

            self.predictor.predict = timed_predict

        def _run_worker(self) -> None:
            records["threads"]["inference workers"].append(threading.get_native_id())
            super()._run_worker()

        def _on_image(self, side, msg) -> None:
            start = time.perf_counter()
            super()._on_image(side, msg)
            records["receive"].append(
                (_stamp_ns(msg.header.stamp), (time.perf_counter() - start) * 1e3)
            )

        def _process(self, job):
            pair.stamp = _stamp_ns(job.header.stamp)
            start = time.perf_counter()
            inferred = super()._process(job)
            records["process"].append((pair.stamp, (time.perf_counter() - start) * 1e3))
            return inferred

        def _publish(self, inferred) -> None:
            start = time.perf_counter()
            super()._publish(inferred)
            records["publish"].append(
                (_stamp_ns(inferred.job.header.stamp), (time.perf_counter() - start) * 1e3)
            )

    node_module.EdgeStereoNode = TimedNode
    try:
        return node_module.main(["edgestereo_node", *ros_args])
    finally:
        node_module.EdgeStereoNode = base
        stats_path.write_text(json.dumps(records), encoding="utf-8")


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
        import array

        import cv2
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
        from stereo_msgs.msg import DisparityImage

        from .data.loaders import MOTORCYCLE_CALIB
        from .qos import input_qos

        width, height = size
        f_px = MOTORCYCLE_CALIB.cam0[0, 0] * width / MOTORCYCLE_CALIB.width
        self.node = rclpy.create_node("edgestereo_bench_peer", context=context)
        qos = input_qos(qos_mode, 5)
        self.messages = []
        for side, pixels, tx in zip(
            ("left", "right"),
            motorcycle_pair(width, height),
            (0.0, -f_px * MOTORCYCLE_CALIB.baseline / 1000.0),
        ):
            if compressed:
                image = CompressedImage(format="rgb8; jpeg compressed bgr8")
                image.data = array.array(
                    "B",
                    cv2.imencode(
                        ".jpg", pixels[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
                    )[1].tobytes(),
                )
            else:
                image = Image(height=height, width=width, encoding="rgb8", step=3 * width)
                image.data = array.array("B", pixels.tobytes())
            info = CameraInfo(
                height=height,
                width=width,
                p=[f_px, 0.0, width / 2, tx, 0.0, f_px, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
            )
            if raw:  # a mildly distorting lens, so that the node really remaps
                info.k, info.r, info.distortion_model = (
                    [f_px, 0.0, width / 2, 0.0, f_px, height / 2, 0.0, 0.0, 1.0],
                    [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                    "plumb_bob",
                )
                info.d = RAW_DISTORTION
            for msg in (image, info):
                msg.header.frame_id = "camera_left_optical"
            image_topic = f"{side}/{'image_raw' if raw else 'image_rect'}" + (
                "/compressed" if compressed else ""
            )
            self.messages.append((self.node.create_publisher(type(image), image_topic, qos), image))
            self.messages.append(
                (self.node.create_publisher(CameraInfo, f"{side}/camera_info", qos), info)
            )
        self.sent: list[int] = []  # stamp ns of every pair
        self.outputs: list[tuple[int, int]] = []  # (stamp ns, received ns) of every disparity
        self.reports: list[dict] = []  # the node's diagnostics values, in arrival order
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.disparity = self.node.create_subscription(
            DisparityImage, "disparity", self._on_disparity, reliable
        )
        self.points: list[int] = []  # stamp ns of every points2 message
        self.points_subscription = (
            self.node.create_subscription(
                PointCloud2,
                "points2",
                lambda msg: self.points.append(_stamp_ns(msg.header.stamp)),
                reliable,
            )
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


def _tail(path: Path, lines: int = 20) -> str:
    return (
        "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
        if path.is_file()
        else ""
    )


def node_weights(weights: Optional[Path], tmp: Path) -> tuple[str, str]:
    """(path for the node's 'weights' parameter, label); random lite weights
    when none are shipped."""
    import torch

    from .model import build_model, save_weights
    from .model.predictor import DEFAULT_WEIGHTS

    if weights is not None:
        if not Path(weights).is_file():
            raise ValueError(f"--weights {weights} does not exist")
        return str(weights), Path(weights).name
    if DEFAULT_WEIGHTS.is_file():
        return str(DEFAULT_WEIGHTS), DEFAULT_WEIGHTS.name
    torch.manual_seed(0)
    return str(save_weights(build_model("lite"), tmp / "lite_random_init.safetensors")), RANDOM_INIT


def thread_cpu_seconds(pid: int) -> dict[int, float]:
    """CPU seconds (user + system) each thread of process ``pid`` has used so far, from /proc;
    {} where there is none."""
    ticks = os.sysconf("SC_CLK_TCK")
    seconds = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return {}
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/stat", encoding="ascii") as f:
                fields = f.read().rsplit(")", 1)[1].split()  # after the name, which may hold spaces
        except OSError:
            continue  # the thread ended meanwhile
        # utime, stime (fields 14 and 15 of stat)
        seconds[int(tid)] = (int(fields[11]) + int(fields[12])) / ticks
    return seconds


def _cpu_shares(
    start: dict, end: dict, seconds: float, roles: dict[str, list[int]]
) -> Optional[dict]:
    """Share of one core each role's threads used in the window: the node's ``roles`` (thread
    ids), its other threads (DDS, logging), and the bench process feeding it."""
    if not start["node"] or not end["node"]:
        return None

    def used(process: str, tids) -> float:
        return (
            sum(end[process].get(tid, 0.0) - start[process].get(tid, 0.0) for tid in tids) / seconds
        )

    named = {tid for tids in roles.values() for tid in tids}
    shares = {role: used("node", tids) for role, tids in roles.items()}
    shares["other node threads"] = used("node", set(end["node"]) - named)
    shares["bench process (feeder)"] = used("bench", end["bench"])
    shares["per inference worker"] = [
        used("node", [tid]) for tid in roles.get("inference workers", [])
    ]
    return shares


def wait_for_node(
    child: subprocess.Popen, log_path: Path, predicate, timeout_s: float, what: str
) -> None:
    """Wait until ``predicate()``; raise with the node's log tail if the node exits or the
    wait times out (``what`` says what was awaited)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if child.poll() is not None:
            raise RuntimeError(
                f"the node exited with code {child.returncode} while {what}; its log "
                f"ends:\n{_tail(log_path)}"
            )
        if time.monotonic() > deadline:
            raise RuntimeError(
                f"timed out after {timeout_s:.0f} s {what}; the node's log ends:\n{_tail(log_path)}"
            )
        time.sleep(0.02)


def start_node_process(command: list[str], log_path: Path) -> subprocess.Popen:
    """The node as a child process, its stdout and stderr in ``log_path``."""
    with open(log_path, "wb") as log_file:
        return subprocess.Popen(
            command,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdout=log_file,
            stderr=subprocess.STDOUT,
        )


@contextmanager
def isolated_dds():
    """This process and its children on a random ROS_DOMAIN_ID, localhost only, with the
    large-image Fast DDS profile; yields the domain and restores the environment after."""
    from .qos import fastdds_profile_path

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


def _measure(
    args: argparse.Namespace, peer: PairFeeder, child: subprocess.Popen, log_path: Path
) -> dict:
    """Warm up, then measure between two diagnostics reports; returns the
    window and both reports."""

    def wait(predicate, timeout_s: float, what: str) -> None:
        wait_for_node(child, log_path, predicate, timeout_s, what)

    def next_report() -> dict:
        count = len(peer.reports)
        wait(lambda: len(peer.reports) > count, 10.0, "waiting for the node's /diagnostics")
        return peer.reports[-1]

    wait(peer.connected, 180.0, "waiting for the node to start and match the bench's topics")
    peer.start()
    time.sleep(args.e2e_warmup)
    wait(lambda: peer.outputs, 120.0, "waiting for the first disparity")

    def cpu() -> dict:
        return {"node": thread_cpu_seconds(child.pid), "bench": thread_cpu_seconds(os.getpid())}

    first = next_report()
    start_ns = time.time_ns()
    cpu_start = cpu()
    time.sleep(args.duration)
    end_ns = time.time_ns()
    cpu_end = cpu()
    peer.stop()
    time.sleep(2.0)  # the pair in flight finishes; no new input, so no new drops
    return {
        "start_ns": start_ns,
        "end_ns": end_ns,
        "first": first,
        "last": next_report(),
        "cpu": (cpu_start, cpu_end),
    }


def stop_node_process(child: subprocess.Popen) -> None:
    if child.poll() is None:
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=30)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _diagnostic(report: dict, key: str) -> str:
    if key not in report:
        raise RuntimeError(
            f"the node's /diagnostics has no '{key}' value; it reports: {', '.join(report)}"
        )
    return report[key]


def _interval_stats(stamps_ns: list[int]) -> dict:
    """Statistics of the gaps between consecutive output stamps, with their coefficient of
    variation (std / mean: 0 for evenly spread outputs)."""
    gaps = np.diff(np.asarray(stamps_ns, dtype=np.int64)) / 1e6
    return {**_stats(list(gaps)), "cv": float(gaps.std() / gaps.mean())}


def _node_timing(records: dict, in_window) -> Optional[dict]:
    """Per published pair in the window: receive + conversion, inference, message
    building + publishing (the worker's time around inference, and its publishing turn,
    not the wait for that turn)."""
    receive: dict[int, float] = {}
    for stamp, ms in records["receive"]:
        receive[stamp] = receive.get(stamp, 0.0) + ms
    inference = {stamp: ms for stamp, ms in records["inference"]}
    publish = {stamp: ms for stamp, ms in records["publish"]}
    rows = [
        (receive.get(stamp, 0.0), ms - inference[stamp] + publish[stamp], inference[stamp])
        for stamp, ms in records["process"]
        if in_window(stamp) and stamp in inference and stamp in publish
    ]
    if not rows:
        return None
    received, published, inferred = (np.asarray(column) for column in zip(*rows))
    overhead = float(received.mean() + published.mean())
    return {
        "pairs": len(rows),
        "receive_ms_mean": float(received.mean()),
        "publish_ms_mean": float(published.mean()),
        "inference_ms": _stats(list(inferred)),
        "overhead_ms_mean": overhead,
        "overhead_share": overhead / float(inferred.mean()),
    }


def e2e_bench(args: argparse.Namespace) -> dict:
    """The node in a child process over loopback DDS, fed ``--rate`` pairs/s;
    returns the JSON report."""
    from .qos import fastdds_profile_path

    if args.duration <= 0 or args.rate <= 0 or args.e2e_warmup < 0:
        raise ValueError(
            f"--duration and --rate must be > 0 and --e2e-warmup >= 0, got {args.duration}, "
            f"{args.rate}, {args.e2e_warmup}"
        )
    machine = machine_info(args.threads or 0)  # 0 until the node's /diagnostics tells its own
    with isolated_dds() as domain, tempfile.TemporaryDirectory(prefix="edgestereo_bench_") as tmp:
        weights, label = node_weights(args.weights, Path(tmp))
        records_path, log_path = Path(tmp) / "node_timing.json", Path(tmp) / "node.log"
        command = [
            sys.executable,
            "-m",
            "edgestereo_ros.benchmark",
            "node",
            str(records_path),
            "--ros-args",
            "-p",
            f"weights:={weights}",
            "-p",
            f"num_threads:={args.threads or 0}",
            "-p",
            f"inference_workers:={args.e2e_workers}",
            "-p",
            f"backend:={args.e2e_backend}",
            "-p",
            f"inference_scale:={float(args.e2e_scale)}",
        ]
        command += [
            "-p",
            f"image_transport:={args.e2e_transport}",
            "-p",
            f"rectify:={str(args.e2e_rectify).lower()}",
            "-p",
            f"camera_refinement:={str(not args.e2e_no_refinement).lower()}",
            "-p",
            f"target_rate_hz:={float(args.e2e_target_rate)}",
        ]
        if args.e2e_points:
            command += [
                "-p",
                "publish_points:=true",
                "-p",
                "max_disparity_spread:=2.0",
                "-p",
                f"avoid_point_cloud_padding:={str(args.e2e_points == 'packed').lower()}",
            ]
        child = start_node_process(command, log_path)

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

        try:
            with spinning_peer(domain, make_peer) as peer:
                window = _measure(args, peer, child, log_path)
        finally:
            stop_node_process(child)
        if not records_path.is_file():
            raise RuntimeError(
                f"the node wrote no timing records (exit code {child.returncode}); its log "
                f"ends:\n{_tail(log_path)}"
            )
        records = json.loads(records_path.read_text(encoding="utf-8"))

    def in_window(stamp: int) -> bool:
        return window["start_ns"] <= stamp < window["end_ns"]

    seconds = (window["end_ns"] - window["start_ns"]) / 1e9
    sent = [stamp for stamp in peer.sent if in_window(stamp)]
    outputs = [(stamp, received) for stamp, received in peer.outputs if in_window(stamp)]
    first, last = window["first"], window["last"]
    threads, workers = (
        int(_diagnostic(last, "threads")),
        int(_diagnostic(last, "inference workers")),
    )
    machine["torch_threads"] = threads
    return {
        "machine": machine,
        "config": {
            "size": list(args.e2e_size),
            "encoding": "rgb8" if args.e2e_transport == "raw" else f"jpeg (quality {JPEG_QUALITY})",
            "rate_hz": args.rate,
            "duration_s": seconds,
            "warmup_s": args.e2e_warmup,
            "weights": label,
            "random_init": label == RANDOM_INIT,
            "threads": threads,
            "inference_workers": workers,
            "input_qos": args.input_qos,
            "backend": args.e2e_backend,
            "inference_scale": args.e2e_scale or None,
            "points2": args.e2e_points,
            "rectify": args.e2e_rectify,
            "camera_refinement": not args.e2e_no_refinement,
            "target_rate_hz": args.e2e_target_rate,
            "ros_domain_id": domain,
            "fastdds_profile": fastdds_profile_path().name,
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "default (rmw_fastrtps_cpp)"),
        },
        "pairs_sent": len(sent),
        "outputs": len(outputs),
        "not_published": len(sent) - len(outputs),
        "input_rate_hz": len(sent) / seconds,
        "output_rate_hz": len(outputs) / seconds,
        "points_rate_hz": sum(1 for stamp in peer.points if in_window(stamp)) / seconds
        if args.e2e_points
        else None,
        "latency_ms": _stats([(received - stamp) / 1e6 for stamp, received in outputs])
        if outputs
        else None,
        "output_interval_ms": _interval_stats([stamp for stamp, _ in outputs])
        if len(outputs) > 2
        else None,
        "dropped_pairs": int(_diagnostic(last, "dropped pairs"))
        - int(_diagnostic(first, "dropped pairs")),
        "node_timing": _node_timing(records, in_window),
        "cpu_share": _cpu_shares(*window["cpu"], seconds, records["threads"]),
        "diagnostics": last,
    }


def _cell(value: Optional[float], fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


def _cpu_cell(shares: Optional[dict]) -> str:
    if not shares:
        return "n/a"
    workers = " + ".join(f"{share:.0%}" for share in shares["per inference worker"])
    return " / ".join(
        [
            f"{shares['inference workers']:.0%} ({workers})",
            *(
                f"{shares[role]:.0%}"
                for role in ("executor", "other node threads", "bench process (feeder)")
            ),
        ]
    )


def e2e_markdown(report: dict) -> str:
    config, latency, timing, interval = (
        report["config"],
        report["latency_ms"] or {},
        report["node_timing"] or {},
        report["output_interval_ms"] or {},
    )
    rate, p95, share = report["output_rate_hz"], latency.get("p95"), timing.get("overhead_share")
    rows = [
        ("input rate Hz", _cell(report["input_rate_hz"], ".1f"), ""),
        (
            "output rate Hz",
            _cell(rate, ".1f"),
            f">= {TARGETS['rate_hz']:g}: {_met(rate >= TARGETS['rate_hz'])}",
        ),
        *(
            [("points2 rate Hz", _cell(report["points_rate_hz"], ".1f"), "")]
            if config.get("points2")
            else []
        ),
        ("latency p50 ms (receipt - stamp)", _cell(latency.get("median"), ".1f"), ""),
        (
            "latency p95 ms",
            _cell(p95, ".1f"),
            f"<= {TARGETS['latency_p95_ms']:g}: "
            f"{_met(p95 is not None and p95 <= TARGETS['latency_p95_ms'])}",
        ),
        (
            "stamp interval between outputs ms, min / p50 / p95 (cv)",
            " / ".join(_cell(interval.get(k), ".0f") for k in ("min", "median", "p95"))
            + f" ({_cell(interval.get('cv'), '.2f')})",
            "",
        ),
        ("dropped pairs (node /diagnostics)", str(report["dropped_pairs"]), ""),
        *(
            [
                (
                    "operating point at the end (target_rate_hz)",
                    f"inference scale {report['diagnostics'].get('inference scale', 'n/a')}, "
                    f"refinement {report['diagnostics'].get('camera refinement', 'n/a')}; "
                    f"{report['diagnostics'].get('rate control', 'n/a')}",
                    "",
                )
            ]
            if config.get("target_rate_hz")
            else []
        ),
        (
            "pairs sent but not published",
            f"{report['not_published']} of {report['pairs_sent']}",
            "",
        ),
        (
            "inference ms mean / p95",
            f"{_cell(timing.get('inference_ms', {}).get('mean'), '.1f')} / "
            f"{_cell(timing.get('inference_ms', {}).get('p95'), '.1f')}",
            "",
        ),
        ("receive + conversion ms per pair", _cell(timing.get("receive_ms_mean"), ".2f"), ""),
        (
            "message building + publishing ms per pair",
            _cell(timing.get("publish_ms_mean"), ".2f"),
            "",
        ),
        (
            "node overhead / inference",
            _cell(share, ".1%"),
            f"<= {TARGETS['overhead_share']:.0%}: "
            f"{_met(share is not None and share <= TARGETS['overhead_share'])}",
        ),
        (
            "CPU, % of one core: inference workers (each) / executor thread / other node threads "
            "/ the bench's feeder process",
            _cpu_cell(report.get("cpu_share")),
            "",
        ),
    ]
    points = (
        f"; points2 ({config['points2']} points) published (max_disparity_spread 2) and received"
        if config.get("points2")
        else ""
    )
    lines = [
        "# edgestereo bench --e2e: the node over loopback DDS",
        "",
        f"Machine: {machine_line(report['machine'])}.",
        f"Input: Motorcycle resized to {config['size'][0]}x{config['size'][1]} "
        f"{config['encoding']}, left/right "
        f"{'image_raw (rectified by the node)' if config.get('rectify') else 'image_rect'} and "
        f"camera_info at {config['rate_hz']:g} Hz ({config['input_qos']}), "
        f"{config['duration_s']:.1f} s measured after {config['warmup_s']:g} s of warm-up; "
        f"weights {config['weights']}; {config['backend']} backend, inference scale "
        f"{config['inference_scale'] or 'of the weights'}"
        f"{'' if config.get('camera_refinement', True) else ', camera refinement off'}; "
        f"{describe_workers(config['inference_workers'], config['threads'])}; Fast DDS profile "
        f"{config['fastdds_profile']}{points}.",
        "",
        "| measure | value | target (issue 5) |",
        "|---|---:|---|",
        *(f"| {name} | {value} | {target} |" for name, value, target in rows),
    ]
    if config["random_init"]:
        lines += ["", f"Weights: {RANDOM_INIT}; the timing is valid, the maps are not."]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from .model import WeightsError

    for name, low in (("threads", 1), ("repeats", 1), ("repeats_paper", 1), ("e2e_workers", 0)):
        value = getattr(args, name)
        if value is not None and value < low:
            print(
                f"edgestereo bench: error: --{name.replace('_', '-')} must be >= {low}, got "
                f"{value}",
                file=sys.stderr,
            )
            return 2
    try:
        if args.soak is not None:
            from .soak import soak, soak_markdown

            report = soak(args.soak, args.rate, args.e2e_size, args.weights, args.threads or 0)
            paths = _write(args.out, "soak", report, soak_markdown(report))
        elif args.e2e:
            report = e2e_bench(args)
            paths = _write(args.out, "e2e", report, e2e_markdown(report))
        else:
            report = predictor_bench(args)
            paths = _write(args.out, "bench", report, predictor_markdown(report))
    except (ValueError, WeightsError, RuntimeError, OSError) as exc:
        print(f"edgestereo bench: error: {exc}", file=sys.stderr)
        return 2
    print(paths[0].read_text(encoding="utf-8"))
    print(f"wrote {paths[0]} and {paths[1]}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 3 or sys.argv[1] != "node":
        sys.exit(
            "usage: python -m edgestereo_ros.benchmark node RECORDS_JSON --ros-args ... (the "
            "--e2e child; run 'edgestereo bench' instead)"
        )
    sys.exit(_serve_node(Path(sys.argv[2]), sys.argv[3:]))
