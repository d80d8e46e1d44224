# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Training objectives.

Song et al., EdgeStereo, Sec. 3.5: masked L1 regression (Eq. 3), the edge-aware smoothness
loss (Eq. 2), deep supervision summed over the S scales, and the class-balanced cross-entropy
of RCF (Liu et al., CVPR 2017) for the edge branch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from .layers import resize, resize_disparity, spatial_size
from .padding import InputPadder

__all__ = [
    "masked_l1",
    "depth_step_weights",
    "edge_aware_smoothness",
    "class_balanced_bce",
    "deep_supervision",
    "edge_supervision",
    "confidence_loss",
    "CONFIDENT_ERROR",
]

CONFIDENT_ERROR = 1.0  # px: what the confidence predicts, that the error is at most this


def valid_mask(gt: torch.Tensor, max_disp: float = 1e4) -> torch.Tensor:
    """Pixels with usable ground truth: finite, > 0 (KITTI's 0 = unknown) and below ``max_disp``."""
    return torch.isfinite(gt) & (gt > 0) & (gt < max_disp)


def masked_l1(
    pred: torch.Tensor,
    gt: torch.Tensor,
    mask: torch.Tensor | None = None,
    weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """L_r = 1/N ||d - d_hat||_1 over the N valid pixels (Eq. 3); 0 when none is valid. With
    ``weight`` (a per-pixel map), the weighted mean over the valid pixels instead."""
    if mask is None:
        mask = valid_mask(gt)
    mask = mask.to(pred.dtype) if weight is None else mask * weight
    count = mask.sum()
    if count == 0:
        return pred.sum() * 0.0
    diff = (pred - torch.where(mask > 0, gt, torch.zeros_like(gt))).abs()
    return (diff * mask).sum() / count


def depth_step_weights(
    gt: torch.Tensor, weight: float, jump: float = 2.0, reach: int = 3
) -> torch.Tensor:
    """[B, 1, H, W]: ``weight`` within ``reach`` px (a square window) of a true depth step, a
    jump above ``jump`` px between two valid 4-neighbours of ``gt``, and 1 elsewhere; the
    training-side twin of ``evaluation.depth_steps``, so a loss can favour the pixels beside the
    steps, where most of the bad-3 error of real pairs lies (a deviation from Eq. 3)."""
    known = torch.where(valid_mask(gt), gt, torch.full_like(gt, float("nan")))
    down = ((known[..., 1:, :] - known[..., :-1, :]).abs() > jump).to(gt.dtype)
    right = ((known[..., :, 1:] - known[..., :, :-1]).abs() > jump).to(gt.dtype)
    steps = F.pad(down, (0, 0, 0, 1)) + F.pad(down, (0, 0, 1, 0))
    steps = steps + F.pad(right, (0, 1)) + F.pad(right, (1, 0))
    near = F.max_pool2d(steps, 2 * reach + 1, stride=1, padding=reach) > 0
    return torch.where(near, torch.full_like(gt, weight), torch.ones_like(gt))


def edge_aware_smoothness(disp: torch.Tensor, edge: torch.Tensor) -> torch.Tensor:
    """L_ds = 1/N sum |d_x d| exp(-|d_x E|) + |d_y d| exp(-|d_y E|) (Eq. 2).

    ``edge`` is the edge probability map, resized to ``disp``'s size.
    """
    edge = resize(edge, spatial_size(disp))
    dx_d = (disp[..., :, 1:] - disp[..., :, :-1]).abs()
    dy_d = (disp[..., 1:, :] - disp[..., :-1, :]).abs()
    dx_e = (edge[..., :, 1:] - edge[..., :, :-1]).abs()
    dy_e = (edge[..., 1:, :] - edge[..., :-1, :]).abs()
    n = disp.shape[-1] * disp.shape[-2] * disp.shape[0] * disp.shape[1]
    return ((dx_d * torch.exp(-dx_e)).sum() + (dy_d * torch.exp(-dy_e)).sum()) / n


def class_balanced_bce(
    logits: torch.Tensor, label: torch.Tensor, balance: float = 1.1, eta: float = 0.5
) -> torch.Tensor:
    """RCF class-balanced cross-entropy, averaged over pixels.

    Positives (label >= eta) weigh alpha = balance * |Y-| / |Y|, negatives (label == 0) weigh
    beta = |Y+| / |Y|; pixels with 0 < label < eta are ignored, as RCF does.
    """
    pos = label >= eta
    neg = label == 0
    n_pos, n_neg = pos.sum().float(), neg.sum().float()
    total = n_pos + n_neg
    if total == 0:
        return logits.sum() * 0.0
    weight = torch.zeros_like(logits)
    weight = torch.where(pos, balance * n_neg / total, weight)
    weight = torch.where(neg, n_pos / total, weight)
    target = pos.to(logits.dtype)
    return (
        F.binary_cross_entropy_with_logits(logits, target, weight=weight, reduction="sum")
        / label.numel()
    )


def edge_supervision(edge_logits: list[torch.Tensor], label: torch.Tensor) -> torch.Tensor:
    """HED/RCF deep supervision: the class-balanced loss summed over side outputs and the fusion,
    the label max-pooled to the logits' grid where it is coarser (so thin edges survive)."""
    size = spatial_size(edge_logits[0])
    if spatial_size(label) != size:
        label = F.adaptive_max_pool2d(label, size)
    return sum((class_balanced_bce(logits, label) for logits in edge_logits), label.new_zeros(()))


def deep_supervision(
    disparities: list[torch.Tensor],
    gt: torch.Tensor,
    edge: torch.Tensor | None = None,
    smoothness_weight: float = 0.0,
    padded: tuple[int, int] | None = None,
) -> torch.Tensor:
    """C = sum_s C_s, C_s = L_r + lambda_ds * L_ds (Sec. 3.5).

    Each d_s is upsampled to the padded full size (``padded``, by default the ground truth's
    padded to a multiple of 64; values scaled with it) and cropped to the ground truth, so sparse
    ground truth is never interpolated. ``gt`` is [B, 1, H, W].
    """
    h, w = gt.shape[-2:]
    padded = padded or InputPadder(h, w).padded_size
    mask = valid_mask(gt)
    total = gt.new_zeros(())
    for disp in disparities:
        full = resize_disparity(disp, padded)[..., :h, :w]
        total = total + masked_l1(full, gt, mask)
        if smoothness_weight > 0 and edge is not None:
            total = total + smoothness_weight * edge_aware_smoothness(
                disp, edge_at(edge, disp, padded)
            )
    return total


def edge_at(edge: torch.Tensor, disp: torch.Tensor, padded: tuple[int, int]) -> torch.Tensor:
    """The (unpadded) edge map placed on ``disp``'s grid: pad to the padded size, then resize."""
    pad_h, pad_w = padded[0] - edge.shape[-2], padded[1] - edge.shape[-1]
    if pad_h or pad_w:
        edge = F.pad(edge, (0, pad_w, 0, pad_h), mode="replicate")
    return resize(edge, spatial_size(disp))


def confidence_loss(
    logits: torch.Tensor, disparity: torch.Tensor, gt: torch.Tensor
) -> torch.Tensor:
    """Binary cross-entropy of the confidence logits (any grid, upsampled to the ground truth's)
    against whether the disparity lies within CONFIDENT_ERROR of it, over the valid pixels."""
    mask = valid_mask(gt)
    if not mask.any():
        return logits.sum() * 0.0
    target = ((disparity.detach() - gt).abs() <= CONFIDENT_ERROR).to(logits.dtype)
    logits = resize(logits, spatial_size(gt))
    return F.binary_cross_entropy_with_logits(logits[mask], target[mask])
