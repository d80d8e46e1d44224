# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""What the confidence ranks, on Motorcycle: ``python bench/confidence_pictures.py --out F``.

Writes six panels: the left image, the network's disparity, its confidence (black 0, white 1),
its error against the ground truth (black to white over 0-3 px, red above 3 px), the network's
most confident pixels at StereoSGBM_3WAY's density, and SGBM's own valid pixels (each in the
disparity colours, black where left out). Prints the kept pixels' EPE and bad-3 for both.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
from sparse_accuracy import most, sgbm_raw

from edgestereo_ros.data.loaders import motorcycle
from edgestereo_ros.evaluation import valid_mask
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.tools.visualize import colorize_disparity, titled


def error_panel(error: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """|d - gt| as grey over 0-3 px, red above 3 px, black without ground truth."""
    grey = (np.clip(np.nan_to_num(error) / 3.0, 0.0, 1.0) * 255).astype(np.uint8)
    panel = np.repeat(grey[..., None], 3, axis=2)
    panel[valid & (error > 3.0)] = (230, 30, 30)
    panel[~valid] = 0
    return panel


def _scores(disparity: np.ndarray, keep: np.ndarray, gt: np.ndarray) -> str:
    error = np.abs(disparity - gt)[keep & valid_mask(gt)]
    density = 100.0 * error.size / valid_mask(gt).sum()
    bad3 = 100 * (error > 3).mean()
    return f"density {density:.1f} %, EPE {error.mean():.3f} px, bad-3 {bad3:.2f} %"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, help="weights file (default: the shipped ones)")
    parser.add_argument("--out", type=Path, required=True, help="picture to write (.jpg or .png)")
    parser.add_argument(
        "--scale", type=float, default=0.5, help="size of the picture against the pair's"
    )
    args = parser.parse_args(argv)
    pair = motorcycle()
    left, right = pair["left"], pair["right"]
    gt = np.asarray(pair["disparity"], dtype=np.float32)
    predictor = StereoPredictor.from_pretrained(args.weights, backend="eager")
    disparity, _, confidence = predictor.predict(left, right, confidence=True)
    sgbm = sgbm_raw(left, right, gt)
    with np.errstate(invalid="ignore"):
        sgbm_valid = np.isfinite(sgbm) & (sgbm > 0)
    density = (sgbm_valid & valid_mask(gt)).sum() / valid_mask(gt).sum()
    kept = most(confidence, gt, density)
    vmin, vmax = np.percentile(disparity, [1, 99])

    def colours(d: np.ndarray, keep: np.ndarray) -> np.ndarray:
        return colorize_disparity(np.where(keep, d, np.nan), vmin, vmax, colorbar=False)

    grey = (np.clip(confidence, 0, 1) * 255).astype(np.uint8)
    panels = [
        titled(left if left.ndim == 3 else np.repeat(left[..., None], 3, 2), "left"),
        titled(colours(disparity, np.ones_like(kept)), "EdgeStereo"),
        titled(
            np.repeat(grey[..., None], 3, axis=2), f"confidence ({predictor.confidence_source})"
        ),
        titled(error_panel(np.abs(disparity - gt), valid_mask(gt)), "error: 0-3 px, red > 3"),
        titled(colours(disparity, kept), "most confident at SGBM's density"),
        titled(colours(sgbm, sgbm_valid), "StereoSGBM_3WAY, its valid pixels"),
    ]
    grid = np.concatenate([np.concatenate(panels[i : i + 3], 1) for i in (0, 3)], 0)
    grid = cv2.resize(grid, None, fx=args.scale, fy=args.scale, interpolation=cv2.INTER_AREA)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(
        str(args.out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80]
    )
    print(f"most confident: {_scores(disparity, kept, gt)}")
    print(f"StereoSGBM_3WAY valid: {_scores(sgbm, sgbm_valid, gt)}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
