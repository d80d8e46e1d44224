# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The residual pyramid's finest scales on the camera's own grid (deviation).

Song et al., EdgeStereo, Sec. 3.3 refines the disparity with residuals (Eq. 1) up to the full
input size. The ``lite`` preset runs the network on the camera image shrunk by
``inference_scale`` (0.5), so its finest estimate lies on a coarse grid of the camera and its
features never see the camera's own pixels. This module adds two residual scales that do, for a
fraction of the network's FLOPs (measured in docs/MODEL.md):

    d_4 = u(d) + r_4(f_4^l, c_4, u(d), E),     d_2 = u(d_4) + r_2(f_2^l, c_2, u(d_4))

f_2 and f_4 are features of the camera images at 1/2 and 1/4 (a stride-2 3x3 convolution of the
image centred by a single grey mean and spread, then a stride-2 and a plain 3x3 convolution on f_2;
each view on its own), c_s the local matching cost of the unit features at 2 r_s + 1 shifts around
the upsampled estimate (``local_correlation``), E the network's edge map; the residual blocks have
two and one hidden layers. d_2 is upsampled bilinearly to the camera size.

With ``steps`` above one, a scale repeats its residual step with a block of its own, the cost read
again around the estimate the previous step left, as RAFT (Teed and Deng, ECCV 2020) iterates its
updates; each further block starts at zero, so a network grown by them starts as it was.

With ``half_depth`` above one, f_2 gains residual blocks of two 3x3 convolutions on 1/2 of the
camera, f_2 + c(relu(c(f_2))) each, the second convolution starting at zero, so a network grown
by them starts as it was: one stride-2 convolution sees 3x3 pixels, little to match on.

With no 1/2 step (``steps`` (n, 0)), d_4 is the refinement's last estimate and is upsampled
bilinearly to the camera size: the 1/2 step's block, local cost and unit features cost about
what the step median does (docs/MODEL.md, "The 1/2 step traded for the step median").

With ``search`` > 0, the 1/4 steps also see the best match of a full-range 1-D correlation
(Sec. 3.1) of the unit features on 1/4 of the camera, d = 0..``search`` cells: its offset from
the step's estimate and its cost. The local cost reaches only ``radius`` cells around the
network's estimate, and a thin structure the network merged into the background lies further
off than that (docs/MODEL.md).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from .correlation import (
    best_match,
    local_correlation,
    row_products,
    unit_features,
    uses_row_products,
)
from .layers import conv3x3, conv_relu, resize, resize_disparity, spatial_size
from .residual_pyramid import EstimationBlock

__all__ = ["CameraRefinement", "Refinement", "ResidualFeatures"]


# one scalar pair: per-channel ImageNet statistics cost a broadcast per camera pixel
GREY_MEAN, GREY_STD = 0.45, 0.225
SEARCH_UNIT = 8.0  # 1/4-grid cells: brings the best match's offsets to about [-6, 6]


class Refinement(NamedTuple):
    """Each scale's estimate, and what it was computed from (the confidence head's cues)."""

    estimates: list[torch.Tensor]  # [d_4, d_2] after each scale's last step, in its own units
    inputs: list[torch.Tensor]  # [u(d), u(d_4)]: what each scale's residuals were added to
    costs: list[torch.Tensor]  # [c_4, c_2] of each scale's first step: 2 r_s + 1 shifts each
    # without a 1/2 step (steps (n, 0)) each list holds the 1/4 scale's alone


class _ScaleInputs(NamedTuple):
    """What every residual step of one scale reads besides the estimate: the local cost's
    radius, both views' features and unit features, the cues, the best match (or None) and the
    unit features' row products where the local cost reads them (or None)."""

    radius: int
    features: list[torch.Tensor]
    units: list[torch.Tensor]
    cues: list[torch.Tensor]
    match: tuple[torch.Tensor, torch.Tensor] | None
    products: torch.Tensor | None


class ResidualFeatures(nn.Module):
    """x + c_2(relu(c_1(x))) at one width, c_2 starting at zero (the block starts as identity)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.body = conv_relu(width, width)
        self.out = conv3x3(width, width)
        nn.init.zeros_(self.out.weight)
        if self.out.bias is not None:
            nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.out(self.body(x))


class CameraRefinement(nn.Module):
    """``widths`` = (f_2, f_4, r_4 block, r_2 block) channels; ``radii`` = (r at 1/4, r at 1/2);
    ``steps`` = residual steps at (1/4, 1/2), 0 at 1/2 for none; ``search``: the best match's
    range at 1/4 (0: no search); ``half_depth``: f_2's stride-2 convolution and its residual
    blocks."""

    grey_shift: torch.Tensor  # a buffer

    def __init__(
        self,
        widths: tuple[int, ...],
        radii: tuple[int, int],
        edge: bool,
        steps: tuple[int, int] = (1, 1),
        search: int = 0,
        half_depth: int = 1,
    ) -> None:
        super().__init__()
        half, quarter, block_quarter, block_half = widths
        self.radii = radii
        self.search = search
        # (x - mean) / std = shift + x / std
        self.register_buffer("grey_shift", torch.tensor(-GREY_MEAN / GREY_STD), persistent=False)
        self.features_half = conv_relu(3, half, stride=2)
        # named apart, so that files of one convolution load unchanged
        self.features_half_blocks = nn.Sequential(
            *(ResidualFeatures(half) for _ in range(half_depth - 1))
        )
        self.features_quarter = nn.Sequential(
            conv_relu(half, quarter, stride=2), conv_relu(quarter, quarter)
        )
        quarter_in = quarter + 2 * radii[0] + 1 + 1 + int(edge) + (2 if search else 0)
        half_in = half + 2 * radii[1] + 1 + 1
        self.block_quarter = EstimationBlock(quarter_in, block_quarter, depth=2)
        self.block_half = EstimationBlock(half_in, block_half, depth=1) if steps[1] else None
        # the further steps, named apart so that files of one step per scale load unchanged
        self.steps_quarter = nn.ModuleList(
            EstimationBlock(quarter_in, block_quarter, depth=2) for _ in range(steps[0] - 1)
        )
        self.steps_half = nn.ModuleList(
            EstimationBlock(half_in, block_half, depth=1) for _ in range(steps[1] - 1)
        )

    def output_convolutions(self) -> list[nn.Conv2d]:
        """Every block's output convolution: each starts at zero (``EstimationBlock``,
        ``ResidualFeatures``)."""
        blocks = [self.block_quarter, self.block_half, *self.steps_quarter, *self.steps_half]
        return [block.out for block in [*blocks, *self.features_half_blocks] if block is not None]

    def _scale(
        self, block: nn.Module, scale: _ScaleInputs, disparity: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """d_s = u(d_{s+1}) + r_s(f_s^l, c_s, u(d_{s+1}), cues) on the features' grid, c_s from
        the views' unit features, with the best match (its offset and cost) where there is
        one; returns d_s, u(d_{s+1}) and c_s."""
        size = spatial_size(scale.features[0])
        disp_up = resize_disparity(disparity, size)
        cost = local_correlation(
            scale.units[0], scale.units[1], disp_up, scale.radius, scale.products
        )
        inputs = [scale.features[0], cost, disp_up] + [resize(cue, size) for cue in scale.cues]
        if scale.match is not None:
            inputs += [(scale.match[0] - disp_up) / SEARCH_UNIT, scale.match[1]]
        residual = block(torch.cat(inputs, dim=1))
        return disp_up + residual, disp_up, cost

    def forward(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        disparity: torch.Tensor,
        edge: torch.Tensor | None,
    ) -> Refinement:
        """Camera images [B, 3, H, W] in [0, 1], the network's estimate (any grid, its own pixel
        units) and edge probability (any grid, or None) -> d_4 and d_2 (d_4 alone without a 1/2
        step), each in its own units."""
        half = [
            self.features_half_blocks(
                self.features_half(torch.add(self.grey_shift, view, alpha=1.0 / GREY_STD))
            )
            for view in (left, right)
        ]
        quarter = [self.features_quarter(view) for view in half]
        quarter_scale = self._steps(
            [self.block_quarter, *self.steps_quarter],
            self.radii[0],
            quarter,
            disparity,
            [edge] if edge is not None else [],
            self.search,
        )
        if self.block_half is None:
            return Refinement(*([part] for part in quarter_scale))
        half_scale = self._steps(
            [self.block_half, *self.steps_half], self.radii[1], half, quarter_scale[0], [], 0
        )
        return Refinement(*(list(parts) for parts in zip(quarter_scale, half_scale)))

    def _steps(
        self,
        blocks: list[nn.Module],
        radius: int,
        features: list[torch.Tensor],
        disparity: torch.Tensor,
        cues: list[torch.Tensor],
        search: int,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One scale's residual steps, a block each, each seeing the best match over ``search``
        cells (0: none) and reading its local cost from one set of row products where there are
        several steps; returns its last estimate, u(d_{s+1}) and the first step's cost."""
        units = [unit_features(view) for view in features]
        match = best_match(units[0], units[1], search) if search else None
        shared = len(blocks) > 1 and uses_row_products(units[0].shape[-1], radius)
        products = row_products(units[0], units[1]) if shared else None
        scale = _ScaleInputs(radius, features, units, cues, match, products)
        estimate, start, cost = self._scale(blocks[0], scale, disparity)
        for block in blocks[1:]:
            estimate = self._scale(block, scale, estimate)[0]
        return estimate, start, cost
