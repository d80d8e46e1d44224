# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Analytic cost of a network: parameters and GFLOP per pair (2 FLOP per multiply-add).

The local matching costs are counted as the formula needs them (2r + 2 products per pixel),
not as the whole rows of products that ``local_correlation`` computes on narrow rows to run faster.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from .correlation import gathered_features_only
from .edgestereo import EdgeStereo

__all__ = ["count_gflops", "count_parameters", "gflops_by_op"]


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def gflops_by_op(
    model: EdgeStereo, height: int, width: int, inference_size: tuple[int, int] | None = None
) -> dict[str, float]:
    """GFLOP of one inference on an ``height`` x ``width`` pair, per counted op ("convolution",
    "bmm", ...), the network run at ``inference_size`` (default: the pair's) and a camera refinement
    at the pair's size where it has work at that scale (as ``StereoPredictor`` runs them)."""
    was_training = model.training
    model.eval()
    size = inference_size or (height, width)
    refine = model.config.refines_camera_grid_at(size[1] / width)
    camera = [torch.zeros(1, 3, height, width)] * 2 if refine else []
    left = torch.zeros(1, 3, *size)
    with FlopCounterMode(display=False) as counter, torch.no_grad(), gathered_features_only():
        model(left, left, *camera)
    model.train(was_training)
    return {
        str(op).split(".")[1]: flops / 1e9
        for op, flops in counter.get_flop_counts()["Global"].items()
    }


def count_gflops(
    model: EdgeStereo, height: int, width: int, inference_size: tuple[int, int] | None = None
) -> float:
    """GFLOP of one inference on an ``height`` x ``width`` pair (convolutions and
    matmuls), as ``gflops_by_op``."""
    return sum(gflops_by_op(model, height, width, inference_size).values())
