"""1-D correlation layer (cost volume F_c).

Song et al., EdgeStereo, Sec. 3.1 and 4.1: the correlation of FlowNet restricted to the
epipolar line, max displacement 40 at 1/4 resolution.
"""
from __future__ import annotations

import torch

__all__ = ["correlation_1d", "soft_argmin"]


def correlation_1d(feat_left: torch.Tensor, feat_right: torch.Tensor, max_displacement: int) -> torch.Tensor:
    """Cost volume c[b, d, y, x] = mean_c  f_l[b, c, y, x] * f_r[b, c, y, x - d], d = 0..D.

    Zero where x < d (the right pixel would lie outside the image).
    Shapes: [B, C, H, W] x2 -> [B, D + 1, H, W].
    """
    if feat_left.shape != feat_right.shape:
        raise ValueError(f"correlation_1d needs equal shapes, got {tuple(feat_left.shape)} and {tuple(feat_right.shape)}")
    b, c, h, w = feat_left.shape
    volume = feat_left.new_zeros(b, max_displacement + 1, h, w)
    for d in range(min(max_displacement + 1, w)):
        if d == 0:
            volume[:, 0] = (feat_left * feat_right).mean(dim=1)
        else:
            volume[:, d, :, d:] = (feat_left[..., d:] * feat_right[..., :-d]).mean(dim=1)
    return volume


def soft_argmin(logits: torch.Tensor) -> torch.Tensor:
    """Expected displacement under softmax(logits) over dim 1: [B, D+1, H, W] -> [B, 1, H, W].

    Displacements d > x (the right pixel would lie outside the image) are left out.
    """
    d_max, w = logits.shape[1], logits.shape[-1]
    outside = torch.arange(d_max, device=logits.device).view(-1, 1) > torch.arange(w, device=logits.device).view(1, -1)
    logits = logits.masked_fill(outside.view(1, d_max, 1, w), float("-inf"))
    prob = torch.softmax(logits, dim=1)
    disp = torch.arange(logits.shape[1], dtype=logits.dtype, device=logits.device).view(1, -1, 1, 1)
    return (prob * disp).sum(dim=1, keepdim=True)
