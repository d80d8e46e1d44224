# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Shipped or own weights files side by side: ``python bench/weights_pictures.py A B --out F``.

One row per pair (``--example motorcycle``, ``--pair LEFT RIGHT``, repeatable; Motorcycle by
default), one colour scale per row: the left image, StereoSGBM_3WAY as it comes (black where it
gives no value) and each file's disparity (a shipped name such as ``quarter`` or ``default``, or
a path). Where the pair has ground truth, each panel's title and the printed line give its EPE
and bad-3.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from edgestereo_ros.evaluation import SGBM, disparity_metrics, num_disparities_for
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS, shipped_or_path
from edgestereo_ros.tools.pictures import add_pair_arguments, named_pairs, panel, write_rows
from edgestereo_ros.tools.visualize import colorize_disparity

SGBM_DISPARITIES = 128  # SGBM's range on a pair without ground truth (the indoor pairs: < 100)


def scored(name: str, disparity: np.ndarray, gt) -> str:
    """``name``, with the map's EPE and bad-3 when there is ground truth."""
    if gt is None:
        return name
    m = disparity_metrics(disparity, gt)
    return f"{name} {m.epe:.2f} px {m.bad3:.1f} %"


def pair_row(predictors: dict, name: str, left, right, gt=None) -> np.ndarray:
    """The pair's panels side by side; prints the pair's line. SGBM is scored with its holes
    filled and the range that covers the ground truth, as ``edgestereo eval`` scores it."""
    known = None if gt is None else gt[np.isfinite(gt)]
    cells = SGBM_DISPARITIES if known is None else num_disparities_for(float(known.max()))
    maps = {"StereoSGBM_3WAY": SGBM(cells, fill=False)(left, right)}
    maps |= {label: p.predict(left, right)[0] for label, p in predictors.items()}
    reference = gt if gt is not None else maps[next(iter(predictors))]
    vmin, vmax = np.percentile(reference[np.isfinite(reference)], [1, 99])
    scoring = maps | {"StereoSGBM_3WAY": SGBM(cells)(left, right)}
    titles = {label: scored(label, disparity, gt) for label, disparity in scoring.items()}
    print(f"{name}: " + "; ".join(titles.values()))
    grey = left if left.ndim == 3 else np.repeat(left[..., None], 3, 2)
    panels = [panel(grey, name)] + [
        panel(colorize_disparity(disparity, vmin, vmax, colorbar=False), titles[label])
        for label, disparity in maps.items()
    ]
    return np.concatenate(panels, axis=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "files", nargs="+", help="weights: 'default', a shipped name ('fast', 'quarter') or a path"
    )
    add_pair_arguments(parser, weights=False)
    args = parser.parse_args(argv)
    paths = {f: DEFAULT_WEIGHTS if f == "default" else shipped_or_path(f) for f in args.files}
    missing = [str(path) for path in paths.values() if not path.is_file()]
    if missing:
        print(f"weights_pictures: error: no weights file {', '.join(missing)}", file=sys.stderr)
        return 2
    predictors = {f: StereoPredictor.from_pretrained(path) for f, path in paths.items()}
    rows = [pair_row(predictors, *pair) for pair in named_pairs(args)]
    write_rows(rows, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
