# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Each step of a lineage on Motorcycle, with its noise: ``python bench/motorcycle_noise.py W1
W2 [W3 ...]``.

For each consecutive pair of weights files (W1 -> W2, W2 -> W3, ...), the EPE and bad-3
differences on Motorcycle at the files' default scale and at 1.0, each with the 95 % interval
of the paired block bootstrap that ``edgestereo select`` prints (evaluation/noise.py): whether a
stage's gain on the one real pair is more than which of its regions happen to be there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from edgestereo_ros.data.loaders import motorcycle
from edgestereo_ros.evaluation.noise import block_bootstrap
from edgestereo_ros.model import StereoPredictor


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", type=Path, nargs="+", help="weights files, oldest first")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if len(args.weights) < 2:
        parser.error("expected at least two weights files to compare")
    import torch

    torch.set_num_threads(args.threads)
    pair = motorcycle()
    maps = {}
    for path in args.weights:
        for scale in (None, 1.0):
            predictor = StereoPredictor.from_pretrained(path, inference_scale=scale)
            maps[path, scale] = np.asarray(predictor.predict(pair["left"], pair["right"])[0])
    for old, new in zip(args.weights, args.weights[1:]):
        for scale in (None, 1.0):
            epe, bad3 = block_bootstrap(maps[old, scale], maps[new, scale], pair["disparity"])
            where = "default scale" if scale is None else "scale 1"
            print(f"{old.name} -> {new.name}, {where}: {epe.text()}, {bad3.text()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
