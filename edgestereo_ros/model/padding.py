# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Pad inputs to a multiple of the network stride (64) and crop outputs back."""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["InputPadder"]


class InputPadder:
    """Replicate-pads the bottom and right edges of [B, C, H, W] tensors to a
    multiple of ``divisor``."""

    def __init__(self, height: int, width: int, divisor: int = 64) -> None:
        self.height, self.width = height, width
        self.pad_h = (-height) % divisor
        self.pad_w = (-width) % divisor

    def pad(self, *tensors: torch.Tensor) -> list[torch.Tensor]:
        if not (self.pad_h or self.pad_w):
            return list(tensors)
        return [F.pad(t, (0, self.pad_w, 0, self.pad_h), mode="replicate") for t in tensors]

    @property
    def padded_size(self) -> tuple[int, int]:
        return self.height + self.pad_h, self.width + self.pad_w

    def unpad(self, tensor: torch.Tensor) -> torch.Tensor:
        return tensor[..., : self.height, : self.width]

    def unpad_coarse(self, tensor: torch.Tensor) -> torch.Tensor:
        """Crop a map on a coarser grid of the padded input to the input's extent, rounded up."""
        (ph, pw), (h, w) = self.padded_size, tensor.shape[-2:]
        return tensor[..., : -(-self.height * h // ph), : -(-self.width * w // pw)]
