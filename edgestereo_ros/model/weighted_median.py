# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Image-guided weighted median at disparity steps (a deviation: not in the paper).

The network's boundaries blur across a depth step: its estimate lives on a coarser grid than
the camera's, and the upsampling cannot put the step back where the image has its edge. Near
every step of the camera-grid disparity (a spread of more than ``STEP_JUMP`` px within
``STEP_REACH`` px), each pixel takes the weighted median of 5 x 5 disparities spread over
``radius`` px around it, each weighted by how alike its colour is to the pixel's own. A pixel
then takes the disparity of the side of the step whose colour it shares: the edge-aware idea of
Sec. 3.4 applied to the output, without training. Away from the steps nothing changes.
"""

from __future__ import annotations

import torch

from .confidence import local_spread
from .layers import unit_float

__all__ = ["weighted_median_at_steps", "step_band", "STEP_JUMP", "STEP_REACH", "COLOUR_SIGMA"]

STEP_JUMP = 3.0  # px of disparity spread that make a step
STEP_REACH = 1  # px either side of a step that the median rewrites
COLOUR_SIGMA = 9.0 / 255.0  # colour difference (RMS over channels) of weight exp(-1/2)
SAMPLES = 5  # per row and column of the window
MIN_RELIABILITY = 1e-3  # so that a window the network is unsure of everywhere keeps a median


def step_band(disparity: torch.Tensor) -> torch.Tensor:
    """[H, W] bool: pixels within ``STEP_REACH`` px of a disparity step, where the disparity
    spans more than ``STEP_JUMP`` px."""
    window = 2 * STEP_REACH + 1
    return local_spread(disparity[None, None], window)[0, 0] > STEP_JUMP


def _window_steps(radius: int) -> torch.Tensor:
    """The ``SAMPLES`` offsets -radius..radius of the window's rows and columns."""
    return torch.linspace(-radius, radius, SAMPLES).round().long().unique()


def _window(band: torch.Tensor, radius: int, height: int, width: int) -> torch.Tensor:
    """[N] flat pixel indices -> [N, 25] flat indices of their 5 x 5 samples, clamped to the
    image (the edge pixel repeats, as replicate padding)."""
    steps = _window_steps(radius)
    rows = ((band // width)[:, None] + steps).clamp_(0, height - 1).mul_(width)
    columns = ((band % width)[:, None] + steps).clamp_(0, width - 1)
    return (rows[:, :, None] + columns[:, None, :]).flatten(1)


def _at(plane: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """A flat plane's values at ``index`` (any shape)."""
    return plane.index_select(0, index.flatten()).view(index.shape)


def _colour_weights(image: torch.Tensor, band: torch.Tensor, window: torch.Tensor) -> torch.Tensor:
    """exp(-RMS colour difference^2 / 2 sigma^2) of each sample to its band pixel, a plane at a
    time: gathers from contiguous planes run several times faster than from pixel-major rows."""
    squares = torch.zeros(window.shape)
    for plane in image[0]:
        flat = plane.reshape(-1)
        samples, centre = unit_float(_at(flat, window)), unit_float(_at(flat, band))
        squares += (samples - centre[:, None]).square_()
    return torch.exp(squares / (-2 * COLOUR_SIGMA**2 * image.shape[1]))


def _weighted_median(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """[N, K] values and weights -> [N]: the smallest value at which the weights reach half."""
    ordered, order = values.sort(dim=1)
    cumulative = weights.gather(1, order).cumsum(dim=1)
    below = (cumulative < cumulative[:, -1:] / 2).sum(dim=1, keepdim=True)
    return ordered.gather(1, below.clamp(max=values.shape[1] - 1))[:, 0]


def weighted_median_at_steps(
    disparity: torch.Tensor,
    image: torch.Tensor,
    radius: int,
    reliability: torch.Tensor | None = None,
) -> torch.Tensor:
    """[H, W] disparity and its [1, C, H, W] left image (uint8, or float in [0, 1]) -> the
    disparity with every pixel near a step replaced by its colour-weighted median over
    ``radius`` px; an [H, W] ``reliability`` in [0, 1] (the ConfidenceHead's) also weighs each
    sample, so that a neighbour the network is unsure of counts less."""
    if radius < 1:
        raise ValueError(f"radius must be >= 1 px, got {radius}")
    height, width = disparity.shape
    if image.shape[-2:] != (height, width):
        raise ValueError(
            f"image {tuple(image.shape[-2:])} and disparity {(height, width)} differ in size"
        )
    band = step_band(disparity).flatten().nonzero()[:, 0]
    if band.numel() == 0:
        return disparity
    window = _window(band, radius, height, width)
    weights = _colour_weights(image[:1], band, window)
    if reliability is not None:
        weights = weights * _at(reliability.reshape(-1), window).clamp(min=MIN_RELIABILITY)
    flat = disparity.reshape(-1)
    out = flat.clone()
    out[band] = _weighted_median(_at(flat, window), weights)
    return out.view(height, width)
