# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The node's ``sgbm_fusion`` against its parts: ``python bench/fusion_accuracy.py [--weights F]``.

On the same pairs in one run, each dataset gets four rows: the network alone, the network with
every confident StereoSGBM pixel in its place (no photometric support test), the network with
``sgbm_fusion`` (``stereo/fusion.py``), and StereoSGBM_3WAY with holes filled, as ``edgestereo
eval`` scores it. Columns: EPE, bad-1 and bad-3 over all valid pixels, EPE and bad-3 near true
depth steps (``evaluation.depth_steps``), and the share of the pixels taken from SGBM.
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
from edgestereo_ros.evaluation.confident_sgbm import confident_sgbm
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.camera import search_range
from edgestereo_ros.stereo.fusion import sgbm_range, supported_labels

METHODS = ("network", "+ every confident SGBM pixel", "+ sgbm_fusion", SGBM.name)


class Sums:
    """One method's pooled error sums over all valid pixels and near the steps, and the pixels
    it took from SGBM."""

    def __init__(self) -> None:
        self.all, self.near, self.taken, self.pixels = ErrorCounts(), ErrorCounts(), 0, 0

    def add(self, disparity: np.ndarray, gt: np.ndarray, near: np.ndarray, taken: int) -> None:
        self.all += error_counts(disparity, gt)
        self.near += error_counts(disparity, np.where(near, gt, np.nan))
        self.taken, self.pixels = self.taken + taken, self.pixels + gt.size

    def row(self, dataset: str, method: str) -> str:
        a, n = self.all.summary(), self.near.summary()
        share = 100.0 * self.taken / max(self.pixels, 1)
        cells = f"{a.epe:.3f} | {a.bad1:.2f} | {a.bad3:.2f} | {n.epe:.3f} | {n.bad3:.2f}"
        return f"| {dataset} | {method} | {cells} | {share:.1f} |"


def pair_maps(predictor: StereoPredictor, pair: dict) -> dict[str, tuple[np.ndarray, int]]:
    """Each method's disparity of one pair, with the count of pixels it took from SGBM."""
    left, right = pair["left"], pair["right"]
    network = predictor.predict(left, right)[0]
    span = search_range(predictor.model.config.max_displacement, predictor.inference_scale)
    confident = confident_sgbm(left, right, sgbm_range([network], span))
    supported = supported_labels(left, right, confident, network)
    gt = np.asarray(pair["disparity"], dtype=np.float32)
    top = float(gt[valid_mask(gt)].max(initial=0.0))
    maps = {}
    for method, labels in zip(METHODS[:3], (None, confident, supported)):
        taken = np.zeros(network.shape, bool) if labels is None else np.isfinite(labels)
        maps[method] = (np.where(taken, labels, network), int(taken.sum()))
    maps[SGBM.name] = (SGBM(num_disparities_for(top))(left, right), gt.size)
    return maps


def fusion_table(predictor: StereoPredictor, datasets: list[str], synthetic_count: int) -> str:
    """The markdown table of the four methods on every dataset."""
    lines = [
        "Near = within 3 px of a true jump above 2 px; SGBM's pixels counted as taken from SGBM.",
        "",
        "| dataset | method | EPE (px) | bad-1 (%) | bad-3 (%) | near steps: EPE (px) | "
        "bad-3 (%) | from SGBM (%) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for dataset in datasets:
        sums = {method: Sums() for method in METHODS}
        for pair in open_pairs(dataset, synthetic_count=synthetic_count):
            gt = np.asarray(pair["disparity"], dtype=np.float32)
            near = depth_steps(gt)
            for method, (disparity, taken) in pair_maps(predictor, pair).items():
                sums[method].add(disparity, gt, near, taken)
        lines += [sums[method].row(dataset, method) for method in METHODS]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, help="weights file; default: the shipped ones")
    parser.add_argument(
        "--dataset",
        action="append",
        metavar="SPEC",
        help="motorcycle | synthetic | synthetic:SPLIT | KIND:ROOT; repeatable "
        "(default: motorcycle, synthetic)",
    )
    parser.add_argument(
        "--synthetic-count", type=int, default=16, metavar="N", help="synthetic pairs (16)"
    )
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch threads (2)")
    args = parser.parse_args(argv)
    if args.synthetic_count < 1 or args.threads < 1:
        parser.error("--synthetic-count and --threads must be >= 1")
    predictor = StereoPredictor.from_pretrained(args.weights, args.threads, backend="eager")
    datasets = args.dataset or ["motorcycle", "synthetic"]
    print(fusion_table(predictor, datasets, args.synthetic_count))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
