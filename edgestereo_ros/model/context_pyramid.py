# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Context pyramid: four parallel branches of growing receptive field.

Song et al., EdgeStereo, Sec. 3.2 and 4.1. Spec strings name the family and the four values:
``C-7_5_3_1`` (convolution: two k x k convs per branch), ``P-2_4_8_16`` (pooling: adaptive
average pooling to n x n cells, 1x1 conv, upsampling), ``D-12_9_6_3`` (dilation: a 3x3 conv of
dilation r, then a 1x1 conv). The output is concat(F_m, four branches), the hierarchical
scene prior.
"""

from __future__ import annotations

import re

import torch
import torch.nn.functional as F
from torch import nn

from .layers import conv_relu, resize, spatial_size

__all__ = ["ContextPyramid", "parse_context_pyramid"]

_SPEC = re.compile(r"^([CPD])-(\d+)_(\d+)_(\d+)_(\d+)$")


def parse_context_pyramid(spec: str) -> tuple[str, tuple[int, int, int, int]]:
    """``"P-2_4_8_16"`` -> ``("P", (2, 4, 8, 16))``; a clear error for anything else."""
    match = _SPEC.match(spec.strip())
    if not match:
        raise ValueError(
            f"context_pyramid {spec!r} is not a spec string: expected C-a_b_c_d (convolution), "
            "P-a_b_c_d (pooling) or D-a_b_c_d (dilation), e.g. 'P-2_4_8_16'"
        )
    family, a, b, c, d = match.groups()
    values = (int(a), int(b), int(c), int(d))
    if min(values) < 1:
        raise ValueError(f"context_pyramid {spec!r}: every value must be >= 1")
    if family == "C" and any(v % 2 == 0 for v in values):
        raise ValueError(f"context_pyramid {spec!r}: convolution kernel sizes must be odd")
    return family, values


class _PoolingBranch(nn.Module):
    def __init__(self, cells: int, in_ch: int, out_ch: int) -> None:
        super().__init__()
        self.cells = cells
        self.conv = conv_relu(in_ch, out_ch, kernel=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = F.adaptive_avg_pool2d(x, self.cells)
        return resize(self.conv(pooled), spatial_size(x))


class ContextPyramid(nn.Module):
    """concat(F_m, branch_1(F_m), ..., branch_4(F_m)) for one spec string."""

    def __init__(self, spec: str, in_ch: int, branch_ch: int) -> None:
        super().__init__()
        self.spec = spec
        family, values = parse_context_pyramid(spec)
        branches: list[nn.Module]
        if family == "C":
            branches = [
                nn.Sequential(conv_relu(in_ch, branch_ch, k), conv_relu(branch_ch, branch_ch, k))
                for k in values
            ]
        elif family == "P":
            branches = [_PoolingBranch(n, in_ch, branch_ch) for n in values]
        else:
            branches = [
                nn.Sequential(
                    conv_relu(in_ch, branch_ch, 3, dilation=r), conv_relu(branch_ch, branch_ch, 1)
                )
                for r in values
            ]
        self.branches = nn.ModuleList(branches)
        self.out_channels = in_ch + 4 * branch_ch

    def forward(self, mixed: torch.Tensor) -> torch.Tensor:
        return torch.cat([mixed] + [branch(mixed) for branch in self.branches], dim=1)
