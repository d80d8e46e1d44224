# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Small building blocks shared by the network modules."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["conv3x3", "conv_relu", "resize", "resize_disparity", "spatial_size", "unit_float"]


def conv3x3(in_ch: int, out_ch: int, stride: int = 1, dilation: int = 1) -> nn.Conv2d:
    return nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=dilation, dilation=dilation)


def conv_relu(
    in_ch: int, out_ch: int, kernel: int = 3, stride: int = 1, dilation: int = 1
) -> nn.Sequential:
    pad = dilation * (kernel - 1) // 2
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, kernel, stride=stride, padding=pad, dilation=dilation),
        nn.ReLU(inplace=True),
    )


def spatial_size(x: torch.Tensor) -> tuple[int, int]:
    """(H, W) of a [..., H, W] tensor, as the (height, width) pair ``resize`` takes."""
    height, width = x.shape[-2:]
    return height, width


def resize(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear resize of a feature or probability map (identity when already that size)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=size, mode="bilinear", align_corners=False)


def resize_disparity(disp: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Resize a disparity map and rescale its values by the width ratio (u(.) of Eq. 1)."""
    if tuple(disp.shape[-2:]) == tuple(size):
        return disp
    return resize(disp, size) * (size[1] / disp.shape[-1])


def unit_float(tensor: torch.Tensor) -> torch.Tensor:
    """uint8 -> float32 in [0, 1] (one pass: the division promotes); float tensors pass through."""
    return tensor.div(255.0) if tensor.dtype == torch.uint8 else tensor
