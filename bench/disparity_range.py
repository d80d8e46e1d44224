# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The disparities a network delivers: ``python bench/disparity_range.py [W1 W2 ...]``.

Issue 20 found large disparities underestimated on the hidden real pair. This script measures
two things on the same inputs in one run. First, the range each weights file delivers at each
``--inference-scale``: photographs (bundled with scikit-image) seen by two views shifted by D px,
a fronto-parallel plane; a shift counts as delivered when the median disparity over the pixels
that have a match is within 1 px of D on every photograph, and the delivered range is the
largest D up to which every shift is. Beside it, the range the correlation searches
(``stereo.camera.search_range``, the node's ``DisparityImage.max_disparity``). Second, EPE and
mean signed error by true disparity, in bins of ``--bin`` px, on each ``--dataset``, for every
network and StereoSGBM_3WAY (holes filled, as ``edgestereo eval``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from edgestereo_ros.data.textures import PHOTO_NAMES, photo_textures
from edgestereo_ros.evaluation import SGBM, num_disparities_for, open_pairs, valid_mask
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.camera import search_range

PHOTOS = ("astronaut", "chelsea", "coffee", "gravel")  # textured: sky would test texture
SHIFT_STEP = 16  # px between the shifts tried
MATCH_MARGIN = 8  # px right of x = D where the median starts: the left border has no match
TOLERANCE = 1.0  # px: a shift is delivered when every photograph's median is this close


def widened(photo: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``photo`` resized to ``size``'s height and 1.5 times its width: room for every shift."""
    width, height = size
    return cv2.resize(photo, (width + width // 2, height), interpolation=cv2.INTER_AREA)


def shifted_pair(wide: np.ndarray, shift: int, width: int) -> tuple[np.ndarray, ...]:
    """Left and right views ``width`` px wide of a ``widened`` photograph as a plane at
    disparity ``shift``: the right view sees every column ``shift`` px further left."""
    return np.ascontiguousarray(wide[:, :width]), np.ascontiguousarray(wide[:, shift:][:, :width])


def recovered(predictor: StereoPredictor, shifts: list[int], size: tuple[int, int]) -> np.ndarray:
    """[photographs, shifts] median disparity over the matched pixels of each shifted pair."""
    photos = [widened(photo_textures()[PHOTO_NAMES.index(name)], size) for name in PHOTOS]
    medians = np.zeros((len(photos), len(shifts)))
    for i, wide in enumerate(photos):
        for j, shift in enumerate(shifts):
            disparity = predictor.predict(*shifted_pair(wide, shift, size[0]))[0]
            medians[i, j] = np.median(disparity[:, shift + MATCH_MARGIN :])
    return medians


def delivered_range(medians: np.ndarray, shifts: list[int]) -> int:
    """The largest shift up to which every shift's median is within ``TOLERANCE`` on every
    photograph (0: not even the first)."""
    good = np.all(np.abs(medians - np.asarray(shifts)) <= TOLERANCE, axis=0)
    if good.all():
        return shifts[-1]
    first_miss = int(np.argmin(good))
    return shifts[first_miss - 1] if first_miss else 0


def range_table(predictors: dict[str, StereoPredictor], size: tuple[int, int]) -> str:
    """One row per network: the searched and the delivered range, then at each shift the median
    furthest from it over the photographs."""
    shifts = list(range(SHIFT_STEP, size[0] // 2 + 1, SHIFT_STEP))
    lines = [
        f"Shifted photographs ({', '.join(PHOTOS)}), {size[0]}x{size[1]}; per shift D the median "
        "disparity furthest from D over them.",
        "",
        "| network | searched (px) | delivered (px) | "
        + " | ".join(f"D={d}" for d in shifts)
        + " |",
        "|---|---:|---:|" + "---:|" * len(shifts),
    ]
    for name, predictor in predictors.items():
        medians = recovered(predictor, shifts, size)
        worst = medians[np.argmax(np.abs(medians - np.asarray(shifts)), axis=0), range(len(shifts))]
        span = search_range(predictor.model.config.max_displacement, predictor.inference_scale)
        cells = " | ".join(f"{m:.0f}" for m in worst)
        lines.append(f"| {name} | {span:.0f} | {delivered_range(medians, shifts)} | {cells} |")
    return "\n".join(lines)


def _true_maximum(gt: np.ndarray) -> float:
    return float(np.asarray(gt)[valid_mask(gt)].max(initial=0.0))


def _add(sums: np.ndarray, disparity: np.ndarray, gt: np.ndarray, edges: np.ndarray) -> None:
    """Per bin of true disparity: add the pixel count, the absolute and the signed error."""
    valid = valid_mask(gt)
    bins = np.digitize(gt[valid], edges) - 1
    error = (disparity - gt)[valid].astype(np.float64)
    for row, weights in enumerate((None, np.abs(error), error)):
        sums[row] += np.bincount(bins, weights, minlength=len(edges))


def bin_sums(
    predictors: dict[str, StereoPredictor], pairs: list[dict], edges: np.ndarray
) -> dict[str, np.ndarray]:
    """[3, bins] sums (pixels, absolute and signed error) of every network and of SGBM."""
    sums = {name: np.zeros((3, len(edges))) for name in [*predictors, SGBM.name]}
    for pair in pairs:
        gt = np.asarray(pair["disparity"], dtype=np.float32)
        maps = {name: p.predict(pair["left"], pair["right"])[0] for name, p in predictors.items()}
        sgbm = SGBM(num_disparities_for(_true_maximum(gt)))
        maps[SGBM.name] = sgbm(pair["left"], pair["right"])
        for name, disparity in maps.items():
            _add(sums[name], disparity, gt, edges)
    return sums


def bin_table(
    predictors: dict[str, StereoPredictor], datasets: list[str], width: float, count: int
) -> str:
    """EPE / mean signed error (px) per bin of true disparity, every method on every dataset."""
    lines = ["EPE / mean signed error (px) by true disparity; n = the bin's valid pixels.", ""]
    for dataset in datasets:
        pairs = list(open_pairs(dataset, synthetic_count=count))
        top = max(_true_maximum(pair["disparity"]) for pair in pairs)
        edges = np.arange(0.0, top + width, width)
        sums = bin_sums(predictors, pairs, edges)
        pixels = sums[SGBM.name][0]
        used = np.flatnonzero(pixels > 0)
        heads = " | ".join(f"{edges[i]:.0f}-{edges[i] + width:.0f}" for i in used)
        lines += [f"| {dataset} | {heads} |", "|---|" + "---:|" * len(used)]
        lines.append("| n | " + " | ".join(f"{int(pixels[i])}" for i in used) + " |")
        for method, (n, absolute, signed) in sums.items():
            cells = " | ".join(f"{absolute[i] / n[i]:.2f} / {signed[i] / n[i]:+.2f}" for i in used)
            lines.append(f"| {method} | {cells} |")
        lines.append("")
    return "\n".join(lines)


def _size(text: str) -> tuple[int, int]:
    width, _, height = text.partition("x")
    return int(width), int(height)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", type=Path, nargs="*", help="weights files; default: shipped")
    parser.add_argument(
        "--inference-scale",
        type=float,
        action="append",
        metavar="S",
        help="scales to run every network at; repeatable (default: the weights' own and 1.0)",
    )
    parser.add_argument(
        "--dataset",
        action="append",
        metavar="SPEC",
        help="datasets of the error-by-disparity table: motorcycle | synthetic | "
        "synthetic:SPLIT | KIND:ROOT; repeatable (default: motorcycle, synthetic:large_disparity)",
    )
    parser.add_argument("--size", type=_size, default=(384, 256), help="WxH of the shifted pairs")
    parser.add_argument("--bin", type=float, default=20.0, help="bin width in px (default 20)")
    parser.add_argument(
        "--synthetic-count", type=int, default=16, metavar="N", help="synthetic pairs (16)"
    )
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch threads (2)")
    args = parser.parse_args(argv)
    if args.bin <= 0 or args.synthetic_count < 1 or args.threads < 1 or min(args.size) < 64:
        parser.error("--bin must be > 0, --synthetic-count and --threads >= 1, --size >= 64x64")
    predictors = {}
    for path in args.weights or [None]:
        own = StereoPredictor.from_pretrained(path, args.threads)
        for scale in dict.fromkeys(args.inference_scale or [own.inference_scale, 1.0]):
            name = f"{path.name if path else 'shipped'} (scale {scale:g})"
            same = scale == own.inference_scale
            predictors[name] = own if same else StereoPredictor.from_pretrained(path, None, scale)
    print(range_table(predictors, args.size))
    print()
    datasets = args.dataset or ["motorcycle", "synthetic:large_disparity"]
    print(bin_table(predictors, datasets, args.bin, args.synthetic_count))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
