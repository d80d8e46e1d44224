# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The node's ``sgbm_fusion`` in pictures: ``python bench/fusion_pictures.py --out F``.

One row per pair (``--example motorcycle``, ``--pair LEFT RIGHT``, repeatable; Motorcycle by
default), five panels with one colour scale per row: the left image, the network, the network
with ``sgbm_fusion``, the pixels taken from SGBM (white) and StereoSGBM_3WAY as it comes (black
where it gives no value). Prints per pair the share taken, each map's mean photometric error
and, where the pair has ground truth, its EPE and bad-3.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from edgestereo_ros.evaluation import SGBM, disparity_metrics
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.stereo.fusion import window_photometric_error
from edgestereo_ros.stereo.pipeline import fuse_with_sgbm
from edgestereo_ros.tools.pictures import add_pair_arguments, named_pairs, panel, write_rows
from edgestereo_ros.tools.visualize import colorize_disparity


def _report(name: str, maps: dict, left, right, gt) -> str:
    """One line: per map its mean photometric error and, with ground truth, EPE and bad-3."""
    cells = []
    for label, disparity in maps.items():
        cell = f"{label}: photometric {window_photometric_error(left, right, disparity).mean():.4f}"
        if gt is not None:
            m = disparity_metrics(disparity, gt)
            cell += f", EPE {m.epe:.3f} px, bad-3 {m.bad3:.2f} %"
        cells.append(cell)
    return f"{name}: " + "; ".join(cells)


def fusion_row(predictor: StereoPredictor, name: str, left, right, gt=None) -> np.ndarray:
    """The five panels of one pair, side by side; prints the pair's line."""
    network = predictor.predict(left, right)[0]
    fused = fuse_with_sgbm(predictor, network, left, right)
    taken = fused != network
    span = int(np.ceil(max(fused.max(), 1.0) / 16.0)) * 16
    sgbm = SGBM(span, fill=False)(left, right)
    vmin, vmax = np.percentile(network, [1, 99])
    colour = {
        "network": network,
        "network + sgbm_fusion": fused,
        "StereoSGBM_3WAY": sgbm,
    }
    print(f"{name}: {100 * taken.mean():.1f} % of the pixels from SGBM")
    print(_report(name, {"network": network, "fused": fused}, left, right, gt))
    grey = left if left.ndim == 3 else np.repeat(left[..., None], 3, 2)
    panels = [panel(grey, name)] + [
        panel(colorize_disparity(m, vmin, vmax, colorbar=False), label)
        for label, m in colour.items()
    ]
    mask = np.repeat((255 * taken).astype(np.uint8)[..., None], 3, 2)
    panels.insert(3, panel(mask, "from SGBM"))
    return np.concatenate(panels, axis=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_pair_arguments(parser)
    args = parser.parse_args(argv)
    predictor = StereoPredictor.from_pretrained(args.weights)
    write_rows([fusion_row(predictor, *pair) for pair in named_pairs(args)], args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
