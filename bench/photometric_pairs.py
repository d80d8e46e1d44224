# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Photometric error on real pairs without ground truth: ``python bench/photometric_pairs.py
W1 [W2 ...] --dir DIR`` (every ``NAME_left.png`` beside a ``NAME_right.png``) or ``--pair LEFT
RIGHT`` (repeatable).

Per pair and map, the mean SSIM + L1 error of the left view rebuilt from the right through the
map (``stereo.fusion.window_photometric_error``, the measure ``edgestereo adapt`` picks its
labels by) over the pixels whose match lies inside the right image, with StereoSGBM_3WAY (holes
filled) beside. It checks candidates on a real camera where no truth exists: lower is a better
fit, not proof of accuracy (a wrong map can fit a repetitive texture as well).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from edgestereo_ros.data.loaders import read_rgb
from edgestereo_ros.evaluation import SGBM
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.fusion import window_photometric_error

SGBM_RANGE = 128  # px: StereoSGBM_3WAY's disparities on pairs of unknown range


def photometric_error(left: np.ndarray, right: np.ndarray, disparity: np.ndarray) -> float:
    """Mean window photometric error over the pixels whose match x - d lies in the right view."""
    error = window_photometric_error(left, right, disparity)
    inside = np.arange(disparity.shape[1])[None, :] - disparity >= 0
    return float(error[inside].mean()) if inside.any() else float("nan")


def pairs_in(directory: Path) -> list[tuple[Path, Path]]:
    """Every ``NAME_left.png`` of ``directory`` that has a ``NAME_right.png``, by name."""
    found = []
    for left in sorted(directory.glob("*_left.png")):
        right = left.with_name(left.name.replace("_left.png", "_right.png"))
        if right.is_file():
            found.append((left, right))
    return found


def photometric_table(
    predictors: dict[str, StereoPredictor], pairs: list[tuple[Path, Path]]
) -> str:
    """The markdown table: one row per pair, one column per map (``predictors`` by their names,
    then SGBM), each with its ratio to the first; then how many pairs each map fits better than
    the first."""
    names = [*predictors, SGBM.name]
    lines = [
        "| pair | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    lower = dict.fromkeys(names, 0)
    for left_path, right_path in pairs:
        left, right = read_rgb(left_path), read_rgb(right_path)
        maps = {name: p.predict(left, right)[0] for name, p in predictors.items()}
        maps[SGBM.name] = SGBM(SGBM_RANGE)(left, right)
        errors = {name: photometric_error(left, right, m) for name, m in maps.items()}
        first = errors[names[0]]
        cells = [f"{e:.4f} ({e / first:.3f})" for e in errors.values()]
        lower.update({name: lower[name] + (e < first) for name, e in errors.items()})
        lines.append(f"| {left_path.name.removesuffix('_left.png')} | " + " | ".join(cells) + " |")
    lines.append(
        f"| pairs below {names[0]} | "
        + " | ".join(f"{lower[n]} of {len(pairs)}" for n in names)
        + " |"
    )
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", type=Path, nargs="+", help="weights files (.safetensors)")
    parser.add_argument("--dir", type=Path, help="a folder of NAME_left.png / NAME_right.png")
    parser.add_argument("--pair", nargs=2, type=Path, action="append", default=[])
    parser.add_argument("--threads", type=int, default=2, metavar="N", help="torch threads (2)")
    args = parser.parse_args(argv)
    pairs = [tuple(p) for p in args.pair] + (pairs_in(args.dir) if args.dir else [])
    if not pairs:
        parser.error("no pairs: give --pair LEFT RIGHT or a --dir with NAME_left.png files")
    names = [w.name for w in args.weights]
    if len(set(names)) < len(names):
        parser.error("two weights files share a name; copy one under another")
    predictors = {
        name: StereoPredictor.from_pretrained(path, args.threads, backend="eager")
        for name, path in zip(names, args.weights)
    }
    print(photometric_table(predictors, pairs))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
