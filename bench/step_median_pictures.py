# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The predictor's ``step_median`` in pictures: ``python bench/step_median_pictures.py --out F``.

One row per pair (``--example motorcycle``, ``--pair LEFT RIGHT``, repeatable; Motorcycle by
default), four panels with one colour scale per row, all cut to the half-width, half-height
window where the median changed the most pixels (twice the detail of the whole view): the left
image, the disparity with the median off, with it on, and the pixels it changed (white). Prints
per pair the share of the pixels changed and, where the pair has ground truth, the EPE and
bad-3 of both maps.
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from edgestereo_ros.evaluation import disparity_metrics
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.tools.pictures import add_pair_arguments, named_pairs, panel, write_rows
from edgestereo_ros.tools.visualize import colorize_disparity


def busiest_window(changed: np.ndarray) -> tuple[slice, slice]:
    """The half-height, half-width window of ``changed`` (H x W bool) holding most of it."""
    height, width = changed.shape
    h, w = height // 2, width // 2
    counts = cv2.boxFilter(changed.astype(np.float32), -1, (w, h), normalize=False)
    y, x = np.unravel_index(np.argmax(counts), counts.shape)
    top = int(np.clip(y - h // 2, 0, height - h))
    left = int(np.clip(x - w // 2, 0, width - w))
    return slice(top, top + h), slice(left, left + w)


def median_row(predictor: StereoPredictor, name: str, left, right, gt=None) -> np.ndarray:
    """The four panels of one pair, side by side; prints the pair's line."""
    predictor.applies_step_median = False
    off = predictor.predict(left, right)[0]
    predictor.applies_step_median = True
    on = predictor.predict(left, right)[0]
    changed = on != off
    line = f"{name}: {100 * changed.mean():.1f} % of the pixels changed"
    if gt is not None:
        for label, disparity in (("off", off), ("on", on)):
            m = disparity_metrics(disparity, gt)
            line += f"; {label}: EPE {m.epe:.3f} px, bad-3 {m.bad3:.2f} %"
    print(line)
    rows, cols = busiest_window(changed)
    vmin, vmax = np.percentile(off, [1, 99])
    grey = left if left.ndim == 3 else np.repeat(left[..., None], 3, 2)
    mask = np.repeat((255 * changed).astype(np.uint8)[..., None], 3, 2)
    return np.concatenate(
        [
            panel(grey[rows, cols], name),
            panel(colorize_disparity(off[rows, cols], vmin, vmax, colorbar=False), "median off"),
            panel(colorize_disparity(on[rows, cols], vmin, vmax, colorbar=False), "median on"),
            panel(mask[rows, cols], "changed"),
        ],
        axis=1,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_pair_arguments(parser)
    args = parser.parse_args(argv)
    predictor = StereoPredictor.from_pretrained(args.weights)
    if not predictor.model.config.step_median:
        parser.error(f"{args.weights or 'the shipped weights'}: no step_median in the weights")
    write_rows([median_row(predictor, *pair) for pair in named_pairs(args)], args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
