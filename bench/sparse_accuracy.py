# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Accuracy of the kept pixels against their density: ``python bench/sparse_accuracy.py``.

The node drops pixels by ``max_disparity_spread`` (depth discontinuities, stereo/invalidation.py)
and by ``min_confidence`` (model/confidence.py). This script scores, on each dataset, the dense
map; each spread threshold, and the most confident pixels at the same density; each confidence
threshold, alone and with a spread; the most confident pixels and the smallest spreads at
StereoSGBM_3WAY's density; and StereoSGBM_3WAY as it comes (its own invalid pixels left out, no
hole filling). Each row gives density (% of the valid ground truth kept), then EPE, bad-1 and
bad-3 over the kept pixels. Thresholds are chosen on the held-out synthetic set; the Motorcycle
pair is not tuned on.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from edgestereo_ros.evaluation import SGBM, num_disparities_for, open_pairs, valid_mask
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.confidence import local_spread
from edgestereo_ros.stereo.invalidation import WINDOW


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


def most(score: np.ndarray, gt: np.ndarray, density: float) -> np.ndarray:
    """The ``density`` share of the valid ground-truth pixels with the highest ``score``."""
    valid = valid_mask(gt)
    count = int(round(density * valid.sum()))
    order = np.argsort(-score[valid], kind="stable")[:count]
    keep = np.zeros(int(valid.sum()), bool)
    keep[order] = True
    mask = np.zeros(gt.shape, bool)
    mask[valid] = keep
    return mask


def _share(keep: np.ndarray, gt: np.ndarray) -> float:
    """The share of the valid ground-truth pixels that ``keep`` keeps."""
    valid = valid_mask(gt)
    return float((keep & valid).sum() / max(valid.sum(), 1))


def sgbm_raw(left: np.ndarray, right: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """StereoSGBM_3WAY without hole filling: NaN or <= 0 where it gives no disparity."""
    finite = gt[np.isfinite(gt)]
    return SGBM(num_disparities_for(float(finite.max()) if finite.size else 0.0), fill=False)(
        left, right
    )


def _spread(disparity: np.ndarray) -> np.ndarray:
    """The local disparity spread that ``max_disparity_spread`` thresholds."""
    return local_spread(torch.from_numpy(disparity)[None, None], WINDOW)[0, 0].numpy()


class DatasetRows:
    """Every row's pooled sums on one dataset."""

    def __init__(self, spreads: list[float], confidences: list[float], both: float) -> None:
        self.rows: dict[str, Kept] = {"EdgeStereo, dense": Kept()}
        self.spreads, self.confidences, self.both = spreads, confidences, both

    def _add(self, name: str, disparity: np.ndarray, keep: np.ndarray, gt: np.ndarray) -> None:
        self.rows.setdefault(name, Kept()).add(disparity, keep, gt)

    def add(self, disparity: np.ndarray, confidence: np.ndarray, gt: np.ndarray, sgbm) -> None:
        spread = _spread(disparity)
        self._add("EdgeStereo, dense", disparity, np.ones(gt.shape, bool), gt)
        for s in self.spreads:
            keep = spread <= s
            self._add(f"EdgeStereo, max_disparity_spread {s:g}", disparity, keep, gt)
            most_confident = most(confidence, gt, _share(keep, gt))
            self._add(
                f"EdgeStereo, most confident at spread {s:g}'s density",
                disparity,
                most_confident,
                gt,
            )
        for c in self.confidences:
            self._add(f"EdgeStereo, min_confidence {c:g}", disparity, confidence >= c, gt)
            both = (confidence >= c) & (spread <= self.both)
            self._add(
                f"EdgeStereo, min_confidence {c:g} + spread {self.both:g}", disparity, both, gt
            )
        with np.errstate(invalid="ignore"):
            sgbm_valid = np.isfinite(sgbm) & (sgbm > 0)
        share = _share(sgbm_valid, gt)
        self._add(
            "EdgeStereo, most confident at SGBM's density",
            disparity,
            most(confidence, gt, share),
            gt,
        )
        self._add(
            "EdgeStereo, smallest spread at SGBM's density", disparity, most(-spread, gt, share), gt
        )
        self._add("StereoSGBM_3WAY, its valid pixels", sgbm, sgbm_valid, gt)


def sparse_table(
    predictor: StereoPredictor,
    datasets: list[str],
    spreads: list[float],
    confidences: list[float],
    synthetic_count: int,
) -> str:
    lines = [
        f"EdgeStereo {predictor.name} ({Path(predictor.source).name}, inference scale "
        f"{predictor.inference_scale:g}, confidence from {predictor.confidence_source}); "
        "StereoSGBM_3WAY without hole filling.",
        "",
        "| dataset | method | density (%) | EPE (px) | bad-1 (%) | bad-3 (%) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for dataset in datasets:
        rows = DatasetRows(spreads, confidences, both=2.0)
        for pair in open_pairs(dataset, synthetic_count=synthetic_count):
            left, right = pair["left"], pair["right"]
            gt = np.asarray(pair["disparity"], dtype=np.float32)
            disparity, _, confidence = predictor.predict(left, right, confidence=True)
            rows.add(disparity, confidence, gt, sgbm_raw(left, right, gt))
        lines += [kept.row(dataset, name) for name, kept in rows.rows.items()]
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
        "--min-confidence",
        type=float,
        action="append",
        metavar="C",
        help="min_confidence to score, alone and with max_disparity_spread 2; repeatable "
        "(default 0.25, 0.5, 0.75)",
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
    confidences = args.min_confidence or [0.25, 0.5, 0.75]
    if min(spreads) <= 0 or args.synthetic_count < 1 or args.threads < 1:
        parser.error("--spread must be > 0, --synthetic-count and --threads >= 1")
    if not all(0 < c <= 1 for c in confidences):
        parser.error("--min-confidence must lie in (0, 1]")
    torch.set_num_threads(args.threads)
    predictor = StereoPredictor.from_pretrained(args.weights, backend="eager")
    datasets = args.dataset or ["motorcycle", "synthetic", "synthetic:v2"]
    print(sparse_table(predictor, datasets, spreads, confidences, args.synthetic_count))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
