# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Before and after ``edgestereo adapt``, side by side: ``python bench/adapt_pictures.py``.

For one pair writes a picture of four panels with one colour scale (printed): the left image,
StereoSGBM_3WAY as it comes (black where it gives no value), the base network and the adapted
one; and prints each map's agreement with the confident SGBM pixels and its photometric error.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from edgestereo_ros.data.loaders import read_rgb
from edgestereo_ros.evaluation import SGBM
from edgestereo_ros.evaluation.confident_sgbm import confident_sgbm
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.tools.visualize import colorize_disparity, titled
from edgestereo_ros.training.adaptation import AdaptPair, PreparedPair, pair_scores


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("left", type=Path)
    parser.add_argument("right", type=Path)
    parser.add_argument("--base", type=Path, help="base weights (default: the shipped ones)")
    parser.add_argument("--adapted", type=Path, required=True)
    parser.add_argument(
        "--num-disparities", type=int, default=64, help="SGBM's range (panel and scores)"
    )
    parser.add_argument("--out", type=Path, required=True, help="picture to write (.png or .jpg)")
    args = parser.parse_args(argv)
    left, right = read_rgb(args.left), read_rgb(args.right)
    sgbm = SGBM(args.num_disparities, fill=False)(left, right)
    maps = {
        name: StereoPredictor.from_pretrained(path).predict(left, right)[0]
        for name, path in (("base", args.base), ("adapted", args.adapted))
    }
    vmin, vmax = np.percentile(np.concatenate([m.ravel() for m in maps.values()]), [1, 99])
    panels = [titled(left, "left")] + [
        titled(colorize_disparity(m, vmin, vmax, colorbar=False), name)
        for name, m in (("StereoSGBM_3WAY", sgbm), *maps.items())
    ]
    grid = np.concatenate([np.concatenate(panels[:2], 1), np.concatenate(panels[2:], 1)], 0)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(
        str(args.out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85]
    )
    print(f"colours: turbo from {vmin:.1f} px (blue) to {vmax:.1f} px (red), black: no value")
    confident = confident_sgbm(left, right, args.num_disparities)
    prepared = PreparedPair(
        AdaptPair(left, right, args.left.stem), confident, confident, maps["base"]
    )
    for name, disp in maps.items():
        s = pair_scores([prepared], [disp])
        print(
            f"{name}: EPE vs confident SGBM {s['sgbm_epe']:.3f} px, bad-1 {s['sgbm_bad1']:.2f} %, "
            f"photometric {s['photometric']:.4f}"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
