# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Accuracy near true depth steps and elsewhere: ``python bench/step_accuracy.py W1 [W2 ...]``.

Issue 20 found most of the bad-3 pixels of both real pairs within 3 px of a depth discontinuity.
This script splits each dataset's valid pixels by ``evaluation.depth_steps`` (within ``--reach``
px of a jump above ``--jump`` px between neighbours) and scores every weights file and
StereoSGBM_3WAY (holes filled, as ``edgestereo eval``) on both parts, on the same pairs in one
run. Each row: the share of the valid pixels near the steps, then EPE, bad-1 and bad-3 near the
steps and elsewhere. ``--occluded-apart`` scores the pixels the right view cannot see
(``evaluation.right_occlusion``) as a third part, first, and keeps the other two to the pixels
both views see.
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
    right_occlusion,
    valid_mask,
)
from edgestereo_ros.model import StereoPredictor

# the pixel sets each row scores, without and with --occluded-apart
PARTS = {
    False: ("near", "elsewhere"),
    True: ("occluded", "near, visible", "elsewhere, visible"),
}


def parts_of(gt: np.ndarray, jump: float, reach: int, occluded_apart: bool) -> list[np.ndarray]:
    """The masks of ``PARTS[occluded_apart]``: near the steps and elsewhere, or the hidden
    pixels, then near and elsewhere among the seen ones."""
    near = depth_steps(gt, jump, reach)
    if not occluded_apart:
        return [near, ~near]
    hidden = right_occlusion(gt)
    return [hidden, near & ~hidden, ~near & ~hidden]


def split_counts(
    disparity: np.ndarray, gt: np.ndarray, parts: list[np.ndarray]
) -> list[ErrorCounts]:
    """Error sums of one dense prediction on each of ``parts``."""
    return [error_counts(disparity, np.where(part, gt, np.nan)) for part in parts]


def _row(dataset: str, method: str, parts: list[ErrorCounts]) -> str:
    """One table row: the first part's share of the valid pixels, then EPE / bad-1 / bad-3 of
    every part."""
    total = max(sum(p.valid_pixels for p in parts), 1)
    share = 100.0 * parts[0].valid_pixels / total
    cells = [f"{m.epe:.3f} | {m.bad1:.2f} | {m.bad3:.2f}" for m in (p.summary() for p in parts)]
    return f"| {dataset} | {method} | {share:.1f} | {' | '.join(cells)} |"


def step_table(
    predictors: dict[str, StereoPredictor],
    datasets: list[str],
    jump: float,
    reach: int,
    synthetic_count: int,
    occluded_apart: bool = False,
) -> str:
    """The markdown table of every method (``predictors`` by their row names, then SGBM) on every
    dataset."""
    names = PARTS[occluded_apart]
    columns = " | ".join(f"{name}: EPE (px) | bad-1 (%) | bad-3 (%)" for name in names)
    lines = [
        f"Near = within {reach} px of a true jump above {jump:g} px; StereoSGBM_3WAY with holes "
        "filled.",
        "",
        f"| dataset | method | {names[0]} (% of valid) | {columns} |",
        "|---|---|" + "---:|" * (1 + 3 * len(names)),
    ]
    for dataset in datasets:
        sums: dict[str, list[ErrorCounts]] = {}
        for pair in open_pairs(dataset, synthetic_count=synthetic_count):
            gt = np.asarray(pair["disparity"], dtype=np.float32)
            parts = parts_of(gt, jump, reach, occluded_apart)
            maps = {
                name: p.predict(pair["left"], pair["right"])[0] for name, p in predictors.items()
            }
            top = float(gt[valid_mask(gt)].max(initial=0.0))
            maps[SGBM.name] = SGBM(num_disparities_for(top))(pair["left"], pair["right"])
            for method, disparity in maps.items():
                counts = split_counts(disparity, gt, parts)
                before = sums.get(method, [ErrorCounts()] * len(parts))
                sums[method] = [a + b for a, b in zip(before, counts)]
        lines += [_row(dataset, method, parts) for method, parts in sums.items()]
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
    parser.add_argument(
        "--occluded-apart",
        action="store_true",
        help="score the pixels the right view cannot see apart, first",
    )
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
    table = step_table(
        predictors, datasets, args.jump, args.reach, args.synthetic_count, args.occluded_apart
    )
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
