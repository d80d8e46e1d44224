# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Hour-glass encoder and the one-stage residual pyramid decoder.

Song et al., EdgeStereo, Sec. 3.3 "Residual Pyramid" and Sec. 4.1: the encoder sub-samples the
scene prior with stride-2 convolutions to 1/64 of the input, giving S = 7 scales (to 1/32 with
``coarsest_scale`` 32, a deviation that spares 640x480 inputs any padding). The disparity
is regressed at the smallest scale and refined on every larger one with a residual,

    d_s = u(d_{s+1}) + r_s,  0 <= s < S                                    (Eq. 1)

where u(.) upsamples by 2 (and doubles the values). Each scale aggregates the skip feature,
the resized edge feature and edge map and, except the smallest, the geometric constraints
[I_L^s, I_R^s, u(d_{s+1}), warped I_R^s, |I_L^s - warped I_R^s|].

Without ``geometry`` (deviation, the ``quarter`` preset) a scale sees u(d_{s+1}) alone of them:
on the camera's own pixels the warps cost about a seventh of the network's time, and the local
matching cost of the features (model/edgestereo.py) gives the block its matching cue.
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

from .layers import conv3x3, conv_relu, resize_disparity, spatial_size

__all__ = [
    "Encoder",
    "EstimationBlock",
    "ResidualPyramid",
    "warp_right_to_left",
    "GEOMETRY_CHANNELS",
]

GEOMETRY_CHANNELS = 13  # I_L (3) + I_R (3) + d (1) + warped I_R (3) + error (3)


def warp_right_to_left(right: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """Synthesise the left view: out[y, x] = right[y, x - disp[y, x]] (bilinear, border-clamped)."""
    b, _, h, w = right.shape
    xs = torch.arange(w, dtype=right.dtype, device=right.device).view(1, 1, w).expand(b, h, w)
    ys = torch.arange(h, dtype=right.dtype, device=right.device).view(1, h, 1).expand(b, h, w)
    x_src = xs - disp[:, 0]
    grid = torch.stack((2.0 * x_src / max(w - 1, 1) - 1.0, 2.0 * ys / max(h - 1, 1) - 1.0), dim=-1)
    return F.grid_sample(right, grid, mode="bilinear", padding_mode="border", align_corners=True)


class Encoder(nn.Module):
    """Scene prior at 1/4 -> skip features at 1/4, 1/8, ... (one per width)."""

    def __init__(self, in_ch: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        stages = [conv_relu(in_ch, widths[0])]
        for prev, width in zip(widths[:-1], widths[1:]):
            stages.append(nn.Sequential(conv_relu(prev, width, stride=2), conv_relu(width, width)))
        self.stages = nn.ModuleList(stages)

    def forward(self, prior: torch.Tensor) -> list[torch.Tensor]:
        skips, x = [], prior
        for stage in self.stages:
            x = stage(x)
            skips.append(x)
        return skips


class EstimationBlock(nn.Module):
    """``depth`` (four in Sec. 4.1) 3x3 conv + ReLU layers and an output 3x3 conv regressing
    disparity or residual."""

    def __init__(self, in_ch: int, width: int, depth: int = 4) -> None:
        super().__init__()
        self.body = nn.Sequential(
            *[conv_relu(in_ch if i == 0 else width, width) for i in range(depth)]
        )
        self.out = conv3x3(width, 1)
        nn.init.zeros_(self.out.weight)
        if self.out.bias is not None:
            nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.body(x))


class ResidualPyramid(nn.Module):
    """Decoder over one block per skip, coarsest first (S = 7 from 1/64 to full size);
    returns the estimates coarsest first, each in its own pixel units.

    ``skip_channels`` lists the skip-feature widths from the coarsest to the finest scale;
    ``extra_channels`` the channels of the per-scale cues (edge feature, edge map, cost prior) added
    at every scale; ``matching_channels`` (same order, 0 = none) those of the local matching cost,
    which sees u(d_{s+1}) and so exists at every scale but the coarsest; ``depth`` the layers of
    every block before its output convolution; ``geometry`` False drops the warping constraints.
    """

    def __init__(
        self,
        skip_channels: list[int],
        extra_channels: int,
        widths: tuple[int, ...],
        matching_channels: list[int] | None = None,
        depth: int = 4,
        geometry: bool = True,
    ) -> None:
        super().__init__()
        self.geometry = geometry
        matching_channels = matching_channels or [0] * len(skip_channels)
        if matching_channels[0]:
            raise ValueError("the coarsest scale has no upsampled estimate to match around")
        blocks = []
        for i, (skip, width, matching) in enumerate(zip(skip_channels, widths, matching_channels)):
            constraints = 0 if i == 0 else GEOMETRY_CHANNELS if geometry else 1
            blocks.append(
                EstimationBlock(skip + extra_channels + constraints + matching, width, depth)
            )
        self.blocks = nn.ModuleList(blocks)

    def forward(
        self,
        skips: list[torch.Tensor],
        cues: Callable[[tuple[int, int]], list[torch.Tensor]],
        left_pyramid: list[torch.Tensor] | None,
        right_pyramid: list[torch.Tensor] | None,
        matching: Callable[[int, torch.Tensor], list[torch.Tensor]] | None = None,
    ) -> list[torch.Tensor]:
        """``skips``, ``left_pyramid`` and ``right_pyramid`` run from the coarsest to the finest
        scale (the image pyramids None without ``geometry``); ``cues(size)`` returns the
        per-scale cue tensors (possibly none), concatenated here with the rest, and
        ``matching(i, u(d_{s+1}))`` the local matching cost at scale index i (possibly none)."""
        disparities: list[torch.Tensor] = []
        for i, (block, skip) in enumerate(zip(self.blocks, skips)):
            size = spatial_size(skip)
            inputs = [skip, *cues(size)]
            if i == 0:
                disparities.append(block(torch.cat(inputs, dim=1)))
                continue
            disp_up = resize_disparity(disparities[-1], size)  # u(d_{s+1})
            if left_pyramid is not None and right_pyramid is not None:
                left, right = left_pyramid[i], right_pyramid[i]
                warped = warp_right_to_left(right, disp_up)
                inputs += [left, right, disp_up, warped, (left - warped).abs()]
            else:
                inputs.append(disp_up)
            if matching is not None:
                inputs += matching(i, disp_up)
            disparities.append(disp_up + block(torch.cat(inputs, dim=1)))  # Eq. (1)
        return disparities
