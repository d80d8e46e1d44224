# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""How much better the camera-grid disparity could get from d_2 by upsampling alone:
``python bench/upsampling_oracle.py [--weights W] [--dataset D]...``.

A convex upsampling (model/convex_upsampling.py) gives each camera pixel a value between the
least and the greatest of the 2x2 cells of d_2 that bilinear interpolation reads for it. The
oracle takes, per pixel, the value in that range closest to the ground truth: the best any such
upsampling of this d_2 can do. Each row gives EPE and bad-3 of the network's own output and of
the oracle, over every valid pixel and over those within 3 px of a ground-truth depth step of
more than 2 px. Synthetic sets only by default: the design is not chosen on Motorcycle.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from edgestereo_ros.evaluation import depth_steps, open_pairs, valid_mask
from edgestereo_ros.model import load_weights
from edgestereo_ros.model.convex_upsampling import support_bounds
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS, image_to_tensor
from edgestereo_ros.training.forward import forward_at_scale


@torch.no_grad()
def score(model, dataset: str, count: int) -> dict[str, list[float]]:
    """Pooled EPE and bad-3 of the output and of the oracle, everywhere and near steps."""
    sums = {k: np.zeros(3) for k in ("output", "oracle", "output near steps", "oracle near steps")}
    scale = model.config.inference_scale
    for scene in open_pairs(dataset, synthetic_count=count):
        views = (image_to_tensor(scene["left"]), image_to_tensor(scene["right"]))
        out = forward_at_scale(model, *views, scale)
        gt = np.asarray(scene["disparity"], np.float32)
        valid = valid_mask(gt)
        output = out.disparity[0, 0].numpy()
        low, high = support_bounds(out.refinements[-1], gt.shape)
        oracle = np.clip(gt, low[0, 0].numpy(), high[0, 0].numpy())
        for name, keep in (("", valid), (" near steps", valid & depth_steps(gt))):
            for method, disparity in (("output", output), ("oracle", oracle)):
                error = np.abs(disparity - gt)[keep]
                sums[method + name] += (error.sum(), (error > 3.0).sum(), error.size)
    return {k: [v[0] / max(v[2], 1), 100.0 * v[1] / max(v[2], 1)] for k, v in sums.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--weights", default=DEFAULT_WEIGHTS)
    parser.add_argument(
        "--dataset", action="append", help="default: synthetic, synthetic:v2, synthetic:thin"
    )
    parser.add_argument("--count", type=int, default=16, help="scenes per synthetic set")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, _ = load_weights(args.weights)
    if not model.config.refines_camera_grid_at(model.config.inference_scale):
        parser.error(f"{args.weights}: no camera refinement at its inference_scale, so no d_2")
    model.train()  # the training-mode output holds d_2
    print("| set | pixels | output EPE / bad-3 | oracle EPE / bad-3 |\n|---|---|---|---|")
    for dataset in args.dataset or ["synthetic", "synthetic:v2", "synthetic:thin"]:
        result = score(model, dataset, args.count)
        for where in ("", " near steps"):
            out, best = result["output" + where], result["oracle" + where]
            print(
                f"| {dataset} | {'all' if not where else where.strip()} | {out[0]:.3f} / "
                f"{out[1]:.2f} % | {best[0]:.3f} / {best[1]:.2f} % |"
            )


if __name__ == "__main__":
    main()
