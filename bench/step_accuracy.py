# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Accuracy near true depth steps and elsewhere: ``python bench/step_accuracy.py W1 [W2 ...]``.

Issue 20 found most of the bad-3 pixels of both real pairs within 3 px of a depth discontinuity.
This script splits each dataset's valid pixels by ``evaluation.depth_steps`` (within ``--reach``
px of a jump above ``--jump`` px between neighbours) and scores every weights file and
StereoSGBM_3WAY (holes filled, as ``edgestereo eval``) on both parts, on the same pairs in one
run. Each row: the share of the valid pixels near the steps, then EPE, bad-1 and bad-3 near the
steps and elsewhere.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from edgestereo_ros.evaluation import (
    SGBM,
    ErrorCounts,
    depth_steps,
    error_counts,
    num_disparities_for,
    open_pairs,
    valid_mask,
)
from edgestereo_ros.model import StereoPredictor


def split_counts(
    disparity: np.ndarray, gt: np.ndarray, near: np.ndarray
) -> tuple[ErrorCounts, ErrorCounts]:
    """Error sums of one dense prediction near the steps and elsewhere."""
    return tuple(error_counts(disparity, np.where(part, gt, np.nan)) for part in (near, ~near))


def _row(dataset: str, method: str, near: ErrorCounts, far: ErrorCounts) -> str:
    """One table row: the share near the steps, then EPE / bad-1 / bad-3 near and elsewhere."""
    share = 100.0 * near.valid_pixels / max(near.valid_pixels + far.valid_pixels, 1)
    cells = [f"{m.epe:.3f} | {m.bad1:.2f} | {m.bad3:.2f}" for m in (near.summary(), far.summary())]
    return f"| {dataset} | {method} | {share:.1f} | {cells[0]} | {cells[1]} |"


def step_table(
    predictors: dict[str, StereoPredictor],
    datasets: list[str],
    jump: float,
    reach: int,
    synthetic_count: int,
) -> str:
    """The markdown table of every method (``predictors`` by their row names, then SGBM) on every
    dataset."""
    lines = [
        f"Near = within {reach} px of a true jump above {jump:g} px; StereoSGBM_3WAY with holes "
        "filled.",
        "",
        "| dataset | method | near (% of valid) | near: EPE (px) | bad-1 (%) | bad-3 (%) | "
        "elsewhere: EPE (px) | bad-1 (%) | bad-3 (%) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for dataset in datasets:
        sums: dict[str, list[ErrorCounts]] = {}
        for pair in open_pairs(dataset, synthetic_count=synthetic_count):
            gt = np.asarray(pair["disparity"], dtype=np.float32)
            near = depth_steps(gt, jump, reach)
            maps = {
                name: p.predict(pair["left"], pair["right"])[0] for name, p in predictors.items()
            }
            top = float(gt[valid_mask(gt)].max(initial=0.0))
            maps[SGBM.name] = SGBM(num_disparities_for(top))(pair["left"], pair["right"])
            for method, disparity in maps.items():
                parts = split_counts(disparity, gt, near)
                sums[method] = [a + b for a, b in zip(sums.get(method, [ErrorCounts()] * 2), parts)]
        lines += [_row(dataset, method, *parts) for method, parts in sums.items()]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", type=Path, nargs="+", help="weights files (.safetensors)")
    parser.add_argument(
        "--dataset",
        action="append",
        metavar="SPEC",
        help="motorcycle | synthetic | synthetic:SPLIT | KIND:ROOT; repeatable "
        "(default: motorcycle, synthetic:thin)",
    )
    parser.add_argument("--jump", type=float, default=2.0, help="step size in px (default 2)")
    parser.add_argument("--reach", type=int, default=3, help="px from a step (default 3)")
    parser.add_argument(
        "--inference-scale", type=float, help="every network's scale; default: the weights' own"
    )
    parser.add_argument(
        "--synthetic-count", type=int, default=16, metavar="N", help="synthetic pairs (16)"
    )
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch threads (2)")
    args = parser.parse_args(argv)
    if args.jump <= 0 or args.reach < 0 or args.synthetic_count < 1 or args.threads < 1:
        parser.error("--jump must be > 0, --reach >= 0, --synthetic-count and --threads >= 1")
    # file names, or whole paths where two files share a name
    names = [w.name for w in args.weights]
    labels = names if len(set(names)) == len(names) else [str(w) for w in args.weights]
    if len(set(labels)) < len(labels):
        parser.error("a weights file is named twice")
    predictors = {}
    for label, path in zip(labels, args.weights):
        p = StereoPredictor.from_pretrained(path, args.threads, args.inference_scale, "eager")
        predictors[f"{label} (scale {p.inference_scale:g})"] = p
    datasets = args.dataset or ["motorcycle", "synthetic:thin"]
    print(step_table(predictors, datasets, args.jump, args.reach, args.synthetic_count))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
