# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Losses that need no ground truth, for adapting a network to unlabeled pairs.

Photometric reconstruction of the left view from the right one through the predicted disparity
(SSIM + L1, as Monodepth, Godard et al. CVPR 2017), with out-of-view and occluded pixels
masked; a robust loss to proxy labels (Tonioni et al., ICCV 2017); and the paper's edge-aware
smoothness (Eq. 2) on the disparity divided by its mean, so that its weight does not depend on
the scene's depth.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from ..model.losses import edge_aware_smoothness

__all__ = [
    "SSIM_WEIGHT",
    "warp_right_to_left",
    "out_of_view",
    "occluded",
    "ssim",
    "photometric_error",
    "photometric_loss",
    "robust_loss",
    "normalised_smoothness",
]

SSIM_WEIGHT = 0.85  # Monodepth's alpha: SSIM term beside (1 - alpha) L1
OCCLUSION_TOLERANCE = 0.5  # px: a nearer pixel must land this close to hide another


def _columns(disp: torch.Tensor) -> torch.Tensor:
    """Column index of every pixel, shaped and typed as ``disp`` [B, 1, H, W]."""
    width = disp.shape[-1]
    return torch.arange(width, dtype=disp.dtype, device=disp.device).expand_as(disp)


def warp_right_to_left(right: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """The right image [B, C, H, W] sampled at x - d (bilinear): the left view it implies."""
    b, _, h, w = right.shape
    x = (_columns(disp) - disp)[:, 0]
    y = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, h, 1).expand(b, h, w)
    grid = torch.stack((2.0 * x / max(w - 1, 1) - 1.0, 2.0 * y / max(h - 1, 1) - 1.0), dim=-1)
    return F.grid_sample(right, grid, mode="bilinear", padding_mode="zeros", align_corners=True)


def out_of_view(disp: torch.Tensor) -> torch.Tensor:
    """Left pixels whose match x - d falls outside the right image."""
    x = _columns(disp) - disp
    return (x < 0) | (x > disp.shape[-1] - 1)


def occluded(disp: torch.Tensor) -> torch.Tensor:
    """Left pixels the right view cannot see: a pixel further right lands at or left of their
    match x - d, so a nearer surface covers it (exact on each row for the given disparity)."""
    target = _columns(disp) - disp
    suffix_min = torch.cummin(target.flip(-1), dim=-1).values.flip(-1)
    beyond = torch.cat(
        (suffix_min[..., 1:], torch.full_like(suffix_min[..., :1], float("inf"))), -1
    )
    return beyond < target + OCCLUSION_TOLERANCE


def ssim(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Per-pixel SSIM over 3 x 3 windows (reflect-padded), as Monodepth computes it."""
    c1, c2 = 0.01**2, 0.03**2
    x, y = F.pad(x, (1, 1, 1, 1), mode="reflect"), F.pad(y, (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y = F.avg_pool2d(x, 3, 1), F.avg_pool2d(y, 3, 1)
    var_x = F.avg_pool2d(x * x, 3, 1) - mu_x**2
    var_y = F.avg_pool2d(y * y, 3, 1) - mu_y**2
    cov = F.avg_pool2d(x * y, 3, 1) - mu_x * mu_y
    num = (2 * mu_x * mu_y + c1) * (2 * cov + c2)
    den = (mu_x**2 + mu_y**2 + c1) * (var_x + var_y + c2)
    return (num / den).clamp(-1.0, 1.0)


def photometric_error(left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor):
    """Per-pixel SSIM + L1 error [B, 1, H, W] of the reconstructed left view, and the mask of
    pixels it is defined on: in view, not occluded, and (for the 3 x 3 SSIM window) not beside
    a pixel that is either. Occlusion is judged on the detached disparity."""
    warped = warp_right_to_left(right, disp)
    error = (
        SSIM_WEIGHT * (1.0 - ssim(left, warped)) / 2.0 + (1 - SSIM_WEIGHT) * (left - warped).abs()
    )
    seen = ~(out_of_view(disp) | occluded(disp.detach()))
    mask = -F.max_pool2d(-seen.to(disp.dtype), 3, 1, padding=1) > 0.5
    return error.mean(1, keepdim=True), mask


def photometric_loss(left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """Mean photometric error over the pixels the right view sees; 0 when it sees none."""
    error, mask = photometric_error(left, right, disp)
    count = mask.sum()
    return (error * mask).sum() / count if count > 0 else disp.sum() * 0.0


def robust_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Smooth L1 (quadratic within 1 px, linear beyond: a proxy label's outliers pull no harder
    than a px each) on ``mask``, summed and divided by every pixel: a pair with few labels
    weighs each as much as a pair with many does, instead of blowing up its few."""
    loss = F.smooth_l1_loss(pred, torch.where(mask, target, pred.detach()), reduction="none")
    return (loss * mask).sum() / mask.numel()


def normalised_smoothness(disp: torch.Tensor, edge: torch.Tensor) -> torch.Tensor:
    """Eq. 2 on ``disp`` divided by its mean (Monodepth2's normalisation)."""
    return edge_aware_smoothness(disp / disp.detach().mean().clamp_min(1e-3), edge)
