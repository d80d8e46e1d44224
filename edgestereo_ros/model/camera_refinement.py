"""The residual pyramid's finest scales on the camera's own grid (deviation).

Song et al., EdgeStereo, Sec. 3.3 refines the disparity with residuals (Eq. 1) up to the full
input size. The ``lite`` preset runs the network on the camera image shrunk by
``inference_scale`` (0.5), so its finest estimate lies on a grid of 1/4 of the camera, and its
features never see the camera's own pixels: on Motorcycle the same weights score 2.28 px at
half size and 1.54 px at full size, for four times the cost. This module adds two residual
scales that do see them, at a fraction of that cost:

    d_4 = u(d) + r_4(f_4^l, c_4, u(d), E),     d_2 = u(d_4) + r_2(f_2^l, c_2, u(d_4))

where f_2 and f_4 are shared features of the camera images at 1/2 and 1/4 (stride-2 3x3
convolutions), c_s the local matching cost of the unit features at 2 r_s + 1 shifts around the
upsampled estimate (``local_correlation``), E the network's edge map; d_2 is upsampled
bilinearly to the camera size.
"""
from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from .correlation import local_correlation, unit_features
from .layers import conv_relu, resize, resize_disparity
from .residual_pyramid import EstimationBlock

__all__ = ["CameraRefinement"]


class CameraRefinement(nn.Module):
    """``widths`` = (f_2, f_4, r_4 block, r_2 block) channels; ``radii`` = (r at 1/4, r at 1/2)."""

    def __init__(self, widths: tuple[int, int, int, int], radii: tuple[int, int], edge: bool) -> None:
        super().__init__()
        half, quarter, block_quarter, block_half = widths
        self.radii = radii
        self.features_half = conv_relu(3, half, stride=2)
        self.features_quarter = nn.Sequential(conv_relu(half, quarter, stride=2), conv_relu(quarter, quarter))
        self.block_quarter = EstimationBlock(quarter + 2 * radii[0] + 1 + 1 + int(edge), block_quarter, depth=2)
        self.block_half = EstimationBlock(half + 2 * radii[1] + 1 + 1, block_half, depth=1)

    def forward(self, left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor, edge: Optional[torch.Tensor]) -> list[torch.Tensor]:
        """Normalised camera images [B, 3, H, W], the network's estimate (any grid, its own pixel
        units) and edge probability (any grid, or None) -> [d_4, d_2], each in its own units."""
        b = left.shape[0]
        half = self.features_half(torch.cat((left, right), dim=0))
        quarter = self.features_quarter(half)
        estimates = []
        for features, block, radius in ((quarter, self.block_quarter, self.radii[0]), (half, self.block_half, self.radii[1])):
            size = tuple(features.shape[-2:])
            disp_up = resize_disparity(disparity if not estimates else estimates[-1], size)
            unit = unit_features(features)
            inputs = [features[:b], local_correlation(unit[:b], unit[b:], disp_up, radius), disp_up]
            if edge is not None and not estimates:
                inputs.append(resize(edge, size))
            estimates.append(disp_up + block(torch.cat(inputs, dim=1)))
        return estimates
