# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Accuracy and time at each operating point ``target_rate_hz`` can choose:
``python bench/operating_points.py [--weights FILE] [--min-scale 0.25]``.

For every point of the ladder (edgestereo_ros/stereo/rate_control.py), from the weights'
default down to the cheapest: Motorcycle EPE and bad-3, the held-out synthetic scenes' EPE,
and the traced predictor's median ms on a 640x480 pair, the points timed round by round in
one process (so their ratios, not their absolute times, are what to quote), with the
relative cost the controller predicts beside the measured one.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from edgestereo_ros.evaluation import evaluate_pairs, open_pairs
from edgestereo_ros.model import load_weights
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.stereo.rate_control import operating_points
from edgestereo_ros.tools.bench.inputs import motorcycle_pair
from edgestereo_ros.tools.bench.machine import machine_info, machine_line


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    parser.add_argument("--min-scale", type=float, default=0.25)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--synthetic-count", type=int, default=16)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_weights(args.weights)
    config = model.config
    points = operating_points(
        config.inference_scale,
        args.min_scale,
        bool(config.camera_refinement),
        bool(config.step_median),
    )
    predictor = make_predictor("trace", model, source=str(args.weights))
    left, right = motorcycle_pair(640, 480)

    def use(point) -> None:
        predictor.inference_scale = point.scale
        predictor.refines_on_camera_grid = point.refine
        predictor.applies_step_median = point.median

    times = {point: [] for point in points}
    for point in points:  # trace every size before timing
        use(point)
        for _ in range(3):
            predictor.predict(left, right)
    for _ in range(args.rounds):
        for point in points:
            use(point)
            start = time.perf_counter()
            predictor.predict(left, right)
            times[point].append((time.perf_counter() - start) * 1e3)
    print(machine_line(machine_info(args.threads)))
    print(f"weights {args.weights.name}; ms: median of {args.rounds} rounds, 640x480, traced\n")
    print(
        "| point | inference_scale | refinement | step median | Motorcycle EPE / bad-3 | "
        "synthetic EPE | ms (640x480) | measured / predicted cost |"
    )
    print("|---:|---:|---|---|---:|---:|---:|---:|")
    base_ms = statistics.median(times[points[0]])
    for i, point in enumerate(points):
        use(point)
        moto = evaluate_pairs(predictor.predict, open_pairs("motorcycle"), sgbm=False)
        synth = evaluate_pairs(
            predictor.predict,
            open_pairs("synthetic", synthetic_count=args.synthetic_count),
            sgbm=False,
        )
        m, s = moto.rows[0].metrics, synth.rows[0].metrics
        ms = statistics.median(times[point])
        print(
            f"| {i + 1} | {point.scale:g} | {'on' if point.refine else 'off'} | "
            f"{'on' if point.median else 'off'} | {m.epe:.3f} / {m.bad3:.2f} | {s.epe:.3f} | "
            f"{ms:.1f} | "
            f"{ms / base_ms:.2f} / {point.relative_cost(points[0]):.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
