# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Per-pixel confidence: how likely the disparity is within 1 px of the truth (not in the paper).

``ConfidenceHead`` is a small learned head on the frozen network (training phase 6). It reads,
on 1/2 of the camera grid, what the camera refinement already computed: the local matching costs
c_4 (around u(d)) and c_2 (around u(d_4)), the two residuals it added, and beside them the
disparity's local spread, its photometric error, the edge map and the image gradient. A network
without a head (or a pair on which the refinement did not run) gets ``spread_confidence``, a
ranking by the same local spread that ``max_disparity_spread`` thresholds.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .camera_refinement import Refinement
from .layers import resize, resize_disparity, spatial_size
from .residual_pyramid import warp_right_to_left

__all__ = ["local_max", "ConfidenceHead", "spread_confidence", "local_spread", "CUE_CHANNELS"]

# spread, photometric error, |r_4|, |r_2|, disparity, edge, image gradient
CUE_CHANNELS = 7
DISPARITY_UNIT = 32.0  # half-grid pixels: brings the disparity cue to about [0, 3]


def local_max(values: torch.Tensor, window: int) -> torch.Tensor:
    """The maximum over a ``window`` x ``window`` neighbourhood (odd window), edges replicated:
    max_pool2d's result, as shifted maxima along rows then columns (torch's max-pool of one
    channel is far slower: docs/MODEL.md, "Per-pixel confidence")."""
    pad, (height, width) = window // 2, values.shape[-2:]
    padded = F.pad(values, (pad, pad, 0, 0), mode="replicate")
    rows = padded[..., :width]
    for shift in range(1, window):
        rows = torch.maximum(rows, padded[..., shift : shift + width])
    padded = F.pad(rows, (0, 0, pad, pad), mode="replicate")
    out = padded[..., :height, :]
    for shift in range(1, window):
        out = torch.maximum(out, padded[..., shift : shift + height, :])
    return out


def local_spread(disparity: torch.Tensor, window: int) -> torch.Tensor:
    """max - min of the disparity in a ``window`` x ``window`` neighbourhood (odd window)."""
    return local_max(disparity, window) + local_max(-disparity, window)


def spread_confidence(disparity: torch.Tensor, window: int = 5) -> torch.Tensor:
    """1 / (1 + spread): the confidence of a network without a head, a ranking by the local
    disparity spread (the cue of ``max_disparity_spread``)."""
    return 1.0 / (1.0 + local_spread(disparity, window))


def _image_gradient(grey: torch.Tensor) -> torch.Tensor:
    """|dI/dx| + |dI/dy| by forward differences, zero on the last row and column."""
    dx = F.pad((grey[..., :, 1:] - grey[..., :, :-1]).abs(), (0, 1, 0, 0))
    dy = F.pad((grey[..., 1:, :] - grey[..., :-1, :]).abs(), (0, 0, 0, 1))
    return dx + dy


class ConfidenceHead(nn.Module):
    """Four 3x3 convolutions (dilations 1, 2, 4, 8) and a 1x1 to one logit on 1/2 of the camera."""

    def __init__(self, radii: tuple[int, int], width: int) -> None:
        super().__init__()
        channels = CUE_CHANNELS + 2 * radii[0] + 1 + 2 * radii[1] + 1
        layers: list[nn.Module] = []
        for dilation in (1, 2, 4, 8):
            layers += [
                nn.Conv2d(channels, width, 3, padding=dilation, dilation=dilation),
                nn.LeakyReLU(0.1, inplace=True),
            ]
            channels = width
        self.layers = nn.Sequential(*layers, nn.Conv2d(width, 1, 1))

    def forward(
        self,
        refinement: Refinement,
        left: torch.Tensor,
        right: torch.Tensor,
        edge: torch.Tensor | None,
    ) -> torch.Tensor:
        """Camera images [B, 3, H, W] in [0, 1] and the refinement's cues -> logits on the c_2
        grid [B, 1, H/2, W/2]; sigmoid(logit) is the confidence. Every cue is resized to that
        grid, disparities in its units."""
        c_4, c_2 = refinement.costs
        size = spatial_size(c_2)
        d_2 = refinement.estimates[1]
        residuals = [
            resize_disparity((estimate - start).abs(), size)
            for estimate, start in zip(refinement.estimates, refinement.inputs)
        ]
        # the channel mean as a sum of slices: mean() over channels_last channels is slower
        grey = [F.avg_pool2d(sum(view.split(1, dim=1)) / 3.0, 2) for view in (left, right)]
        grey = [resize(view, size) for view in grey]
        photometric = (grey[0] - warp_right_to_left(grey[1], d_2)).abs()
        edge_cue = resize(edge, size) if edge is not None else torch.zeros_like(d_2)
        parts = [
            torch.log1p(local_spread(d_2, 3)),
            photometric,
            *(torch.log1p(r) for r in residuals),
            d_2 / DISPARITY_UNIT,
            edge_cue,
            _image_gradient(grey[0]),
            resize(c_4, size),
            c_2,
        ]
        return self.layers(torch.cat(parts, dim=1))
