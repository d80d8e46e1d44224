# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""1-D correlation layer (cost volume F_c).

Song et al., EdgeStereo, Sec. 3.1 and 4.1: the correlation of FlowNet restricted to the
epipolar line, max displacement 40 at 1/4 resolution.

Each image row is one matrix product: for a tile of ``TILE`` left pixels, the products with
every right pixel they can match (the tile shifted by 0..D) come from one batched matmul over
all rows, and the band x - d is gathered from it. On a CPU this runs at matmul speed instead
of D + 1 elementwise passes over the features.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from typing import Iterator

import torch
import torch.nn.functional as F

__all__ = [
    "correlation_1d",
    "best_match",
    "local_correlation",
    "row_products",
    "uses_row_products",
    "soft_argmin",
    "unit_features",
    "gathered_features_only",
]

TILE = 64  # left pixels per batched matmul; each computes TILE x (TILE + D) products per row
# local_correlation computes whole rows of products (W + 2 per pixel) instead of gathering its
# 2r + 2 right features per pixel while W + 2 <= this many times 2r + 2: on narrow rows a row of
# products costs less than the gather, on wide ones far more (docs/SPEED.md, "Local costs")
ROW_PRODUCTS_MAX_RATIO = 20
_ROW_PRODUCTS: ContextVar[bool] = ContextVar("row_products", default=True)


@contextmanager
def gathered_features_only() -> Iterator[None]:
    """Within it (this thread only), ``local_correlation`` always gathers the right
    features: the arithmetic the formula needs, which ``flops.py`` counts; the row products
    compute more to run faster."""
    token = _ROW_PRODUCTS.set(False)
    try:
        yield
    finally:
        _ROW_PRODUCTS.reset(token)


def unit_features(features: torch.Tensor) -> torch.Tensor:
    """Per-pixel L2-normalised features scaled by sqrt(C): the channel mean of
    products is the cosine."""
    return F.normalize(features, dim=1) * features.shape[1] ** 0.5


def correlation_1d(
    feat_left: torch.Tensor, feat_right: torch.Tensor, max_displacement: int
) -> torch.Tensor:
    """Cost volume c[b, d, y, x] = mean_c  f_l[b, c, y, x] * f_r[b, c, y, x - d], d = 0..D.

    Zero where x < d (the right pixel would lie outside the image).
    Shapes: [B, C, H, W] x2 -> [B, D + 1, H, W] (channels_last in memory).
    """
    if feat_left.shape != feat_right.shape:
        raise ValueError(
            f"correlation_1d needs equal shapes, got {tuple(feat_left.shape)} and "
            f"{tuple(feat_right.shape)}"
        )
    b, c, h, w = feat_left.shape
    d_count = max_displacement + 1
    rows_left = feat_left.permute(0, 2, 3, 1).reshape(b * h, w, c)  # [N, W, C], N = B*H rows
    rows_right = feat_right.permute(0, 2, 1, 3).reshape(b * h, c, w)  # [N, C, W]
    shifts = torch.arange(d_count, device=feat_left.device)
    tiles = []
    for x0 in range(0, w, TILE):
        x1 = min(x0 + TILE, w)
        r0 = max(x0 - max_displacement, 0)
        products = torch.bmm(rows_left[:, x0:x1], rows_right[:, :, r0:x1]) / c  # [N, x1-x0, x1-r0]
        # [T, D+1]
        x_right = torch.arange(x0, x1, device=feat_left.device).view(-1, 1) - shifts.view(1, -1)
        inside = x_right >= 0
        # entries with x_right < 0 are masked below
        index = (x_right - r0).clamp(min=0).expand(b * h, -1, -1)
        tiles.append(products.gather(2, index) * inside)
    volume = torch.cat(tiles, dim=1) if len(tiles) > 1 else tiles[0]  # [N, W, D+1]
    return volume.view(b, h, w, d_count).permute(0, 3, 1, 2)


def _outside(volume: torch.Tensor) -> torch.Tensor:
    """[1, D+1, 1, W] mask of a cost volume's displacements d > x (outside the right view)."""
    d_count, w = volume.shape[1], volume.shape[-1]
    d = torch.arange(d_count, device=volume.device).view(-1, 1)
    return (d > torch.arange(w, device=volume.device).view(1, -1)).view(1, d_count, 1, w)


def best_match(
    feat_left: torch.Tensor, feat_right: torch.Tensor, max_displacement: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Winner-take-all over ``correlation_1d``: per pixel the displacement d = 0..D (d <= x) of
    the highest cost (the smallest d among equal ones), and that cost. Each tile's row products
    are maximised in place, the band outside 0..D at -inf, instead of gathering a volume.
    Shapes: [B, C, H, W] x2 -> [B, 1, H, W] x2."""
    b, c, h, w = feat_left.shape
    rows_left = feat_left.permute(0, 2, 3, 1).reshape(b * h, w, c)
    # the right view's columns last to first, so the first of equal maxima has the smallest d
    rows_right = feat_right.flip(3).permute(0, 2, 1, 3).reshape(b * h, c, w)
    peaks, shifts = [], []
    for x0 in range(0, w, TILE):
        x1 = min(x0 + TILE, w)
        r0 = max(x0 - max_displacement, 0)
        x = torch.arange(x0, x1, device=feat_left.device).view(-1, 1)
        d = x - (x1 - 1 - torch.arange(x1 - r0, device=feat_left.device).view(1, -1))
        band = torch.zeros(d.shape, device=feat_left.device, dtype=feat_left.dtype)
        band.masked_fill_((d < 0) | (d > max_displacement), float("-inf"))
        products = torch.baddbmm(
            band.expand(b * h, -1, -1),
            rows_left[:, x0:x1],
            rows_right[:, :, w - x1 : w - r0],
            alpha=1.0 / c,
        )
        peak, column = products.max(dim=2)  # [N, x1 - x0]
        peaks.append(peak)
        shifts.append(column + (x.view(1, -1) - x1 + 1))
    peak = torch.cat(peaks, dim=1).view(b, h, 1, w).permute(0, 2, 1, 3)
    index = torch.cat(shifts, dim=1).view(b, h, 1, w).permute(0, 2, 1, 3)
    return index.to(feat_left.dtype), peak


def soft_argmin(logits: torch.Tensor) -> torch.Tensor:
    """Expected displacement under softmax(logits) over dim 1: [B, D+1, H, W] -> [B, 1, H, W].

    Displacements d > x (the right pixel would lie outside the image) are left out.
    """
    logits = logits.masked_fill(_outside(logits), float("-inf"))
    prob = torch.softmax(logits, dim=1)
    disp = torch.arange(logits.shape[1], dtype=logits.dtype, device=logits.device).view(1, -1, 1, 1)
    return (prob * disp).sum(dim=1, keepdim=True)


def uses_row_products(width: int, radius: int) -> bool:
    """Whether ``local_correlation`` at this width and radius reads whole rows of products
    (``row_products``) rather than gathering the right features."""
    return _ROW_PRODUCTS.get() and width + 2 <= ROW_PRODUCTS_MAX_RATIO * (2 * radius + 2)


def row_products(feat_left: torch.Tensor, feat_right: torch.Tensor) -> torch.Tensor:
    """Every left pixel's products with its whole right row, padded with one zero pixel on
    either side, one batched matmul: [B, C, H, W] x2 -> [B*H, W, W + 2]. Steps that read the
    local cost of the same features around several estimates share them."""
    b, c, h, w = feat_left.shape
    left = feat_left.permute(0, 2, 3, 1).reshape(b * h, w, c)
    padded = F.pad(feat_right, (1, 1))  # the zero pixels at -1 and w
    return torch.bmm(left, padded.permute(0, 2, 1, 3).reshape(b * h, c, w + 2))


def local_correlation(
    feat_left: torch.Tensor,
    feat_right: torch.Tensor,
    disp: torch.Tensor,
    radius: int,
    products: torch.Tensor | None = None,
) -> torch.Tensor:
    """Matching cost around an estimate (deviation, see model/edgestereo.py):

        c[b, k, y, x] = mean_c f_l[b, c, y, x] * f_r[b, c, y, x - disp[b, y, x] - (k - radius)],

    k = 0..2 * radius, the right features interpolated linearly along the row and zero outside
    the image (as in ``correlation_1d``). The 2r + 2 whole-pixel costs around floor(disp) are
    gathered once and each output blends two neighbours by the fractional part, which equals
    sampling the features (the cost is linear in them) at a fraction of grid_sample's time.
    Each row is padded with one zero pixel on either side and every shift outside the image
    reads one of them, so no mask is needed. Narrow rows gather the costs from every left
    pixel's products with its whole right row (``row_products``, or ``products`` where the
    caller has them); wide ones gather the right features first (``ROW_PRODUCTS_MAX_RATIO``).
    Shapes: [B, C, H, W] x2 and disparity [B, 1, H, W] -> [B, 2r + 1, H, W].
    """
    b, c, h, w = feat_left.shape
    whole = torch.floor(disp)
    frac = disp - whole
    shifts = torch.arange(-radius, radius + 2, dtype=disp.dtype, device=disp.device)
    xs = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, w, 1)
    # [B, H, W, 2r+2] in the padded row
    x_src = (xs - whole.view(b, h, w, 1) - shifts).clamp_(-1, w).long() + 1
    if products is None and uses_row_products(w, radius):
        products = row_products(feat_left, feat_right)
    if products is not None:
        costs = products.gather(2, x_src.view(b * h, w, -1))
    else:
        left = feat_left.permute(0, 2, 3, 1).reshape(b * h * w, c, 1)
        rows = torch.arange(b * h, device=disp.device).view(b, h, 1, 1) * (w + 2)
        # pixel-major: each gather copies C values
        right = F.pad(feat_right, (1, 1)).permute(0, 2, 3, 1).reshape(b * h * (w + 2), c)
        gathered = right.index_select(0, (rows + x_src).view(-1)).view(b * h * w, 2 * radius + 2, c)
        costs = torch.bmm(gathered, left)
    costs = costs.view(b, h, w, -1).permute(0, 3, 1, 2)  # [B, 2r+2, H, W]
    return torch.lerp(costs[:, :-1], costs[:, 1:], frac) / c
