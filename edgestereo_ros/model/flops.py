"""Analytic cost of a network: parameters and GFLOP per pair (2 FLOP per multiply-add)."""
from __future__ import annotations

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

__all__ = ["count_gflops", "count_parameters", "gflops_by_op"]


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def gflops_by_op(model: nn.Module, height: int, width: int, inference_size: tuple[int, int] | None = None) -> dict[str, float]:
    """GFLOP of one inference on an ``height`` x ``width`` pair, per counted op ("convolution", "bmm", ...),
    the network run at ``inference_size`` (default: the pair's) and a camera refinement at the pair's size."""
    was_training = model.training
    model.eval()
    camera = torch.zeros(1, 3, height, width)
    left = torch.zeros(1, 3, *(inference_size or (height, width)))
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        model(left, left, camera, camera) if model.config.camera_refinement else model(left, left)
    model.train(was_training)
    return {str(op).split(".")[1]: flops / 1e9 for op, flops in counter.get_flop_counts()["Global"].items()}


def count_gflops(model: nn.Module, height: int, width: int, inference_size: tuple[int, int] | None = None) -> float:
    """GFLOP of one inference on an ``height`` x ``width`` pair (convolutions and matmuls), as ``gflops_by_op``."""
    return sum(gflops_by_op(model, height, width, inference_size).values())
