# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Image-guided convex upsampling of the camera refinement's d_2 to the camera grid (deviation).

Song et al., EdgeStereo, Sec. 3.3 refines the residual pyramid up to the full input size. The
``lite`` camera refinement stops at 1/2 of the camera, and a bilinear u(d_2) blends foreground
and background along every depth edge. After RAFT (Teed and Deng, ECCV 2020, Sec. 3.3), each
camera pixel instead takes a convex combination of the 2x2 cells of 2 d_2 that bilinear
interpolation reads (its own cell, the one beside it, the one above or below it, the diagonal):

    d_1(x) = sum_k w_k(x) 2 d_2(k),    w(x) = softmax_k(m_k(x)),

the logits m predicted on the 1/2 grid from the camera's own pixels in that cell (a space-to-depth
of the left view, as a 3x3 convolution sees it), the 3x3 neighbours' differences to the cell's
value and the edge map, so a pixel beside an edge can take one side instead of a blend. The
output layer starts at zero with biases log(bilinear weights), so a new module is u(d_2) before
it is trained.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .camera_refinement import GREY_MEAN, GREY_STD
from .layers import resize

__all__ = ["ConvexUpsampling", "GUIDE_CHANNELS", "support_bounds"]

NEIGHBOURS = 9  # the 3x3 cells around each cell of the 1/2 grid: the guide's differences
SUPPORT = 4  # the cells a camera pixel reads: the 2x2 that bilinear interpolation reads
SUBPIXELS = 4  # camera pixels per cell
GUIDE_CHANNELS = 3 * SUBPIXELS + NEIGHBOURS + 1  # the cell's pixels, neighbour differences, edge
DIFFERENCE_UNIT = 8.0  # camera pixels: brings the neighbours' differences to about [-5, 5]
BILINEAR_WEIGHTS = (0.5625, 0.1875, 0.1875, 0.0625)  # the cell, its row, its column, diagonal


def support_offsets(subpixel: int) -> list[tuple[int, int]]:
    """(dy, dx) of the cells that camera pixel ``subpixel`` (row-major in its cell) reads, in
    the order of ``BILINEAR_WEIGHTS``: toward the pixel's own side of the cell."""
    oy, ox = (-1 if subpixel // 2 == 0 else 1), (-1 if subpixel % 2 == 0 else 1)
    return [(0, 0), (0, ox), (oy, 0), (oy, ox)]


class ConvexUpsampling(nn.Module):
    """A 3x3 convolution of ``width`` channels and a 1x1 to 4 x 4 logits, on 1/2 of the camera."""

    support: torch.Tensor  # a buffer

    def __init__(self, width: int) -> None:
        super().__init__()
        self.hidden = nn.Conv2d(GUIDE_CHANNELS, width, 3, padding=1)
        self.logits = nn.Conv2d(width, SUPPORT * SUBPIXELS, 1)
        # each sub-pixel's support cells among the 3x3 neighbours (row-major), in logit order
        support = [3 * (1 + dy) + 1 + dx for s in range(SUBPIXELS) for dy, dx in support_offsets(s)]
        self.register_buffer("support", torch.tensor(support), persistent=False)

    def start_as_bilinear(self) -> None:
        """Zero the output weights and set its biases so the module begins as u(d_2)."""
        with torch.no_grad():
            self.logits.weight.zero_()
            assert self.logits.bias is not None  # built with one
            self.logits.bias.copy_(torch.tensor(BILINEAR_WEIGHTS).log().repeat(SUBPIXELS))

    def forward(
        self, disparity: torch.Tensor, left: torch.Tensor, edge: torch.Tensor | None
    ) -> torch.Tensor:
        """d_2 [B, 1, h, w] in its own units, the camera's left view [B, 3, H, W] in [0, 1]
        (h = ceil(H / 2)) and the edge map (any grid, or None) -> d_1 [B, 1, H, W] in camera
        pixels."""
        b, _, h, w = disparity.shape
        height, width = left.shape[-2:]
        padded = F.pad(2.0 * disparity, (1, 1, 1, 1), mode="replicate")
        neighbours = torch.cat(
            [
                padded[..., 1 + y : 1 + y + h, 1 + x : 1 + x + w]
                for y in (-1, 0, 1)
                for x in (-1, 0, 1)
            ],
            dim=1,
        )
        edge_cue = resize(edge, (h, w)) if edge is not None else torch.zeros_like(disparity)
        cues = torch.cat([(neighbours - 2.0 * disparity) / DIFFERENCE_UNIT, edge_cue], dim=1)
        hidden = self._from_pixels(left, (h, w)) + F.conv2d(
            cues.contiguous(memory_format=torch.channels_last),
            self.hidden.weight[:, 3 * SUBPIXELS :],
            padding=1,
        )
        logits = self._logits(F.leaky_relu(hidden, 0.1)).view(b, SUBPIXELS, SUPPORT, h, w)
        values = neighbours.index_select(1, self.support).view(b, SUBPIXELS, SUPPORT, h, w)
        cells = (torch.softmax(logits, dim=2) * values).sum(2)
        return F.pixel_shuffle(cells, 2)[..., :height, :width]

    def _logits(self, hidden: torch.Tensor) -> torch.Tensor:
        """The 1x1 output convolution as one matmul that writes channel-major [B, 16, h, w]
        whatever ``hidden``'s layout, so the softmax reduces over planes, not 4-wide rows."""
        b, c, h, w = hidden.shape
        assert self.logits.bias is not None  # built with one
        bias = self.logits.bias.view(1, -1, 1).expand(b, -1, h * w)
        weight = self.logits.weight.view(1, -1, c).expand(b, -1, -1)
        return torch.baddbmm(bias, weight, hidden.flatten(2)).view(b, -1, h, w)

    def _from_pixels(self, left: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """The hidden convolution's share of the cell's 2x2 camera pixels (normalised), with its
        bias: its 3x3 kernel over their 12 channels (pixel_unshuffle's order) is the same
        6x6 stride-2 kernel over the camera view itself, run without a space-to-depth copy."""
        h, w = size
        if left.shape[-2:] != (2 * h, 2 * w):
            left = F.pad(left, (0, 2 * w - left.shape[-1], 0, 2 * h - left.shape[-2]), "replicate")
        view = torch.add(-GREY_MEAN / GREY_STD, left, alpha=1.0 / GREY_STD)
        weight = self.hidden.weight[:, : 3 * SUBPIXELS]
        # [out, (c, y, x), ky, kx] -> [out, c, (ky, y), (kx, x)]
        kernel = weight.reshape(-1, 3, 2, 2, 3, 3).permute(0, 1, 4, 2, 5, 3).reshape(-1, 3, 6, 6)
        return F.conv2d(view, kernel, self.hidden.bias, stride=2, padding=2)


def support_bounds(disparity: torch.Tensor, size: tuple[int, int]) -> tuple[torch.Tensor, ...]:
    """The least and the greatest of the cells of 2 d_2 [B, 1, h, w] that each camera pixel of
    ``size`` reads: the range any ``ConvexUpsampling`` output lies in ([B, 1, *size] each)."""
    # every 2x2 window of the padded grid: the support of one camera pixel per sub-pixel
    cells = F.unfold(F.pad(2.0 * disparity, (1, 1, 1, 1), mode="replicate"), 2)
    cells = cells.view(disparity.shape[0], SUPPORT, disparity.shape[-2] + 1, -1)
    return tuple(
        F.interpolate(bound, scale_factor=2.0)[..., 1 : 1 + size[0], 1 : 1 + size[1]]
        for bound in (cells.amin(1, keepdim=True), cells.amax(1, keepdim=True))
    )
