# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Accuracy of the kept pixels against their density: ``python bench/sparse_accuracy.py``.

The node's ``max_disparity_spread`` marks depth discontinuities invalid (edgestereo_ros/
invalidation.py). This script scores, on each dataset, the dense map, the map with each
spread threshold, and StereoSGBM_3WAY as it comes (its own invalid pixels left out, no hole
filling): density (% of the valid ground truth kept), then EPE, bad-1 and bad-3 over the kept
pixels. Thresholds are chosen on the held-out synthetic set; the Motorcycle pair is not tuned on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from edgestereo_ros.evaluation import SGBM, num_disparities_for, open_pairs, valid_mask
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.invalidation import discontinuities


class Kept:
    """Pooled error sums over the kept pixels of several pairs."""

    def __init__(self) -> None:
        self.valid = self.kept = self.bad1 = self.bad3 = 0
        self.error = 0.0

    def add(self, disparity: np.ndarray, keep: np.ndarray, gt: np.ndarray) -> None:
        valid = valid_mask(gt)
        kept = valid & keep
        error = np.abs(disparity[kept] - gt[kept])
        self.valid += int(valid.sum())
        self.kept += int(kept.sum())
        self.error += float(error.sum())
        self.bad1 += int((error > 1.0).sum())
        self.bad3 += int((error > 3.0).sum())

    def row(self, dataset: str, method: str) -> str:
        n = max(self.kept, 1)
        return (
            f"| {dataset} | {method} | {100.0 * self.kept / max(self.valid, 1):.1f} | "
            f"{self.error / n:.3f} | {100.0 * self.bad1 / n:.2f} | {100.0 * self.bad3 / n:.2f} |"
        )


def sparse_table(
    predictor: StereoPredictor, datasets: list[str], spreads: list[float], synthetic_count: int
) -> str:
    lines = [
        f"EdgeStereo {predictor.name} ({Path(predictor.source).name}, inference scale "
        f"{predictor.inference_scale:g}); StereoSGBM_3WAY without hole filling.",
        "",
        "| dataset | method | density (%) | EPE (px) | bad-1 (%) | bad-3 (%) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for dataset in datasets:
        dense, sgbm = Kept(), Kept()
        filtered = {spread: Kept() for spread in spreads}
        for pair in open_pairs(dataset, synthetic_count=synthetic_count):
            left, right, gt = (
                pair["left"],
                pair["right"],
                np.asarray(pair["disparity"], dtype=np.float32),
            )
            disparity, _ = predictor.predict(left, right)
            dense.add(disparity, np.ones(gt.shape, bool), gt)
            for spread, kept in filtered.items():
                kept.add(disparity, ~discontinuities(disparity, spread), gt)
            finite = gt[np.isfinite(gt)]
            raw = SGBM(
                num_disparities_for(float(finite.max()) if finite.size else 0.0), fill=False
            )(left, right)
            with np.errstate(invalid="ignore"):
                sgbm.add(raw, np.isfinite(raw) & (raw > 0), gt)
        lines.append(dense.row(dataset, "EdgeStereo, dense"))
        lines += [
            kept.row(dataset, f"EdgeStereo, max_disparity_spread {spread:g}")
            for spread, kept in filtered.items()
        ]
        lines.append(sgbm.row(dataset, "StereoSGBM_3WAY, its valid pixels"))
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--weights",
        type=Path,
        help="weights file (.safetensors); default: the weights shipped in the package",
    )
    parser.add_argument(
        "--dataset",
        action="append",
        metavar="SPEC",
        help="motorcycle | synthetic | KIND:ROOT; repeatable (default: both)",
    )
    parser.add_argument(
        "--spread",
        type=float,
        action="append",
        metavar="PX",
        help="max_disparity_spread to score; repeatable (default 1, 1.5, 2, 3)",
    )
    parser.add_argument(
        "--synthetic-count",
        type=int,
        default=64,
        metavar="N",
        help="held-out synthetic pairs (default 64)",
    )
    parser.add_argument(
        "--threads", type=int, default=2, metavar="N", help="torch threads (default 2)"
    )
    args = parser.parse_args(argv)
    spreads = args.spread or [1.0, 1.5, 2.0, 3.0]
    if min(spreads) <= 0 or args.synthetic_count < 1 or args.threads < 1:
        parser.error("--spread must be > 0, --synthetic-count and --threads >= 1")
    torch.set_num_threads(args.threads)
    predictor = StereoPredictor.from_pretrained(args.weights)
    print(
        sparse_table(
            predictor, args.dataset or ["motorcycle", "synthetic"], spreads, args.synthetic_count
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
