# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Weights files and backends timed pair by pair in one process: \
``python bench/ab_weights.py A B ...``.

On shared cores a benchmark run's absolute times drift with the load; alternating the
networks call by call gives each the same moments, so their ratio is what to quote. Prints a
markdown table: median ``predict`` ms per backend and file, the ratio to the first file (same
backend) and to the first backend (same file), and StereoSGBM_3WAY timed in the same rounds.
``--confidence`` times each network with ``predict(..., confidence=True)`` too, in the same
rounds, and gives its ratio to the network without. See bench/README.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

from edgestereo_ros.evaluation.sgbm import SGBM
from edgestereo_ros.model import load_weights
from edgestereo_ros.stereo.allocator import retain_freed_memory
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.tools.bench.inputs import (
    SGBM_BLOCK_SIZE,
    motorcycle_pair,
    parse_size,
    sgbm_disparities_for,
)
from edgestereo_ros.tools.bench.machine import machine_info, machine_line


def _ms(fn) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def compare(
    files: list[Path],
    size: tuple[int, int],
    backends: list[str],
    rounds: int,
    warmup: int,
    threads: int,
    confidence: bool = False,
) -> str:
    """Every (backend, file) network (and with ``confidence`` each with its confidence too)
    timed once per round, all in the same rounds."""
    torch.set_num_threads(threads)
    left, right = motorcycle_pair(*size)
    sgbm = SGBM(sgbm_disparities_for(size[0]), SGBM_BLOCK_SIZE, fill=False)  # as edgestereo bench
    predictors = {
        (backend, path): make_predictor(backend, load_weights(path)[0])
        for backend in backends
        for path in files
    }
    flags = (False, True) if confidence else (False,)
    runs = [(key, flag) for key in predictors for flag in flags]
    for key, flag in runs:
        for _ in range(warmup):
            predictors[key].predict(left, right, confidence=flag)
    times: list[list[float]] = [[] for _ in runs]
    sgbm_ms = []
    for _ in range(rounds):
        for i, (key, flag) in enumerate(runs):
            times[i].append(_ms(lambda: predictors[key].predict(left, right, confidence=flag)))
        sgbm_ms.append(_ms(lambda: sgbm(left, right)))
    medians = {(*key, flag): statistics.median(t) for (key, flag), t in zip(runs, times)}
    lines = [
        f"Machine: {machine_line(machine_info(threads))}.",
        f"Input: Motorcycle resized to {size[0]}x{size[1]}; {rounds} rounds, each timing every "
        f"network once, after {warmup} warm-up runs each.",
        "",
        "| backend | weights | confidence | median ms | x first file | x first backend | "
        "x without confidence | StereoSGBM_3WAY ms, same rounds |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for (backend, path, flag), median in medians.items():
        ratios = (
            median / medians[backend, files[0], flag],
            median / medians[backends[0], path, flag],
            median / medians[backend, path, False],
        )
        lines.append(
            f"| {backend} | {path.name} | {'yes' if flag else 'no'} | {median:.1f} | "
            + " | ".join(f"{r:.3f}" for r in ratios)
            + f" | {statistics.median(sgbm_ms):.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    retain_freed_memory()  # as the node and the edgestereo CLI do
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "weights",
        nargs="+",
        type=Path,
        help="weights files (.safetensors); ratios are to the first",
    )
    parser.add_argument(
        "--size",
        type=parse_size,
        default=(640, 480),
        metavar="WxH",
        help="input size (default 640x480)",
    )
    parser.add_argument(
        "--backends", default="eager,trace", help="comma-separated backends (default eager,trace)"
    )
    parser.add_argument("--rounds", type=int, default=25, help="alternated rounds (default 25)")
    parser.add_argument(
        "--warmup", type=int, default=3, help="untimed runs per network (default 3)"
    )
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    parser.add_argument(
        "--confidence", action="store_true", help="time each network with its confidence too"
    )
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    missing = [str(path) for path in args.weights if not path.is_file()]
    if missing:
        parser.error(f"weights file(s) not found: {', '.join(missing)}")
    print(
        compare(
            args.weights,
            args.size,
            args.backends.split(","),
            args.rounds,
            args.warmup,
            args.threads,
            args.confidence,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
