# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Throughput of pairs run side by side: ``python bench/workers.py [--configs 1x1,1x2,2x1]``.

The node's ``inference_workers`` run W pairs at once, each on its own thread with T torch
threads. This script measures, in one process, the pairs per second and the latency of each
W x T configuration for a fixed time, the configurations alternated round by round so that
each sees the same moments of a shared machine, with StereoSGBM_3WAY run the same ways in
the same rounds (OpenCV releases the GIL as a traced graph does). Prints a markdown table.
See bench/README.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Callable, NamedTuple

import cv2
import torch

from edgestereo_ros.evaluation.sgbm import SGBM
from edgestereo_ros.stereo.allocator import retain_freed_memory
from edgestereo_ros.stereo.backends import NODE_BACKENDS, load_predictor
from edgestereo_ros.tools.bench.inputs import (
    SGBM_BLOCK_SIZE,
    motorcycle_pair,
    parse_by,
    parse_size,
    sgbm_disparities_for,
)
from edgestereo_ros.tools.bench.machine import machine_info, machine_line


class Config(NamedTuple):
    workers: int
    threads: int

    def __str__(self) -> str:
        return f"{self.workers}x{self.threads}"


def parse_configs(text: str) -> list[Config]:
    """'1x1,2x1' -> [Config(1, 1), Config(2, 1)]: workers x torch threads each."""
    configs = []
    for item in text.split(","):
        workers, threads = parse_by(item, "WORKERSxTHREADS items such as 2x1")
        if workers < 1 or threads < 1:
            raise argparse.ArgumentTypeError(f"workers and threads must be >= 1, got {item!r}")
        configs.append(Config(workers, threads))
    return configs


class Run(NamedTuple):
    pairs_per_s: float
    latencies_ms: list[float]


def run_side_by_side(
    job: Callable[[], object], config: Config, seconds: float, set_threads: Callable[[int], None]
) -> Run:
    """``config.workers`` threads call ``job`` (each at least once) until
    ``seconds`` have passed."""
    set_threads(config.threads)
    latencies: list[float] = []
    lock = threading.Lock()
    start = time.perf_counter()
    stop = start + seconds

    def loop() -> None:
        while True:
            began = time.perf_counter()
            job()
            with lock:
                latencies.append((time.perf_counter() - began) * 1e3)
            if time.perf_counter() >= stop:
                return

    threads = [
        threading.Thread(target=loop, name=f"bench-worker-{i}") for i in range(config.workers)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return Run(len(latencies) / (time.perf_counter() - start), latencies)


def compare(
    weights: Path | None,
    size: tuple[int, int],
    backend: str,
    configs: list[Config],
    rounds: int,
    seconds: float,
    warmup: int,
) -> str:
    """Every configuration of the network and of SGBM, once per round, in the same rounds."""
    left, right = motorcycle_pair(*size)
    predictor = load_predictor(backend, str(weights) if weights else None)
    sgbm = SGBM(sgbm_disparities_for(size[0]), SGBM_BLOCK_SIZE, fill=False)  # as edgestereo bench
    for _ in range(warmup):
        predictor.predict(left, right)
        sgbm(left, right)
    methods = {
        f"EdgeStereo {predictor.name}, {backend}": (
            lambda: predictor.predict(left, right),
            torch.set_num_threads,
        ),
        "StereoSGBM_3WAY": (lambda: sgbm(left, right), cv2.setNumThreads),
    }
    runs: dict[tuple[str, Config], list[Run]] = {
        (name, config): [] for name in methods for config in configs
    }
    for _ in range(rounds):
        for name, (job, set_threads) in methods.items():
            for config in configs:
                runs[name, config].append(run_side_by_side(job, config, seconds, set_threads))
    lines = [
        f"Machine: {machine_line(machine_info(max(c.threads for c in configs)))}.",
        f"Input: Motorcycle resized to {size[0]}x{size[1]}; weights "
        f"{Path(predictor.source).name}; {rounds} rounds of {seconds:g} s per configuration, "
        f"alternated, after {warmup} warm-up runs. Workers x threads: pairs run side by side, "
        "each on its own thread with that many torch (or OpenCV) threads.",
        "",
        "| method | workers x threads | pairs/s per round | median pairs/s | x first "
        "configuration | median latency ms |",
        "|---|---|---|---:|---:|---:|",
    ]
    for name in methods:
        first = statistics.median(run.pairs_per_s for run in runs[name, configs[0]])
        for config in configs:
            rates = [run.pairs_per_s for run in runs[name, config]]
            latency = statistics.median(ms for run in runs[name, config] for ms in run.latencies_ms)
            lines.append(
                f"| {name} | {config} | {', '.join(f'{rate:.2f}' for rate in rates)} | "
                f"{statistics.median(rates):.2f} | {statistics.median(rates) / first:.2f} | "
                f"{latency:.1f} |"
            )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    retain_freed_memory()  # as the node and the edgestereo CLI do
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--weights", type=Path, help="weights file (.safetensors); default: the shipped weights"
    )
    parser.add_argument(
        "--size",
        type=parse_size,
        default=(640, 480),
        metavar="WxH",
        help="input size (default 640x480)",
    )
    parser.add_argument(
        "--backend",
        choices=NODE_BACKENDS,
        default=NODE_BACKENDS[0],
        help=f"as the node's backend (default {NODE_BACKENDS[0]})",
    )
    parser.add_argument(
        "--configs",
        type=parse_configs,
        default=parse_configs("1x1,1x2,2x1"),
        metavar="WxT,...",
        help="workers x threads to compare; ratios are to the first (default 1x1,1x2,2x1)",
    )
    parser.add_argument("--rounds", type=int, default=3, help="alternated rounds (default 3)")
    parser.add_argument(
        "--seconds",
        type=float,
        default=10.0,
        help="seconds per configuration and round (default 10)",
    )
    parser.add_argument(
        "--warmup",
        type=int,
        default=2,
        help="untimed runs first (default 2; the first traces the graph)",
    )
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.seconds <= 0:
        parser.error(
            f"--rounds must be >= 1 and --seconds > 0, got {args.rounds} and {args.seconds}"
        )
    if args.weights is not None and not args.weights.is_file():
        parser.error(f"weights file not found: {args.weights}")
    print(
        compare(
            args.weights,
            args.size,
            args.backend,
            args.configs,
            args.rounds,
            args.seconds,
            args.warmup,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
