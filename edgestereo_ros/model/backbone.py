# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Shared (siamese) VGG-16 shallow backbone, conv1_1 to conv3_3.

Song et al., EdgeStereo, Sec. 3.1 "Basic Architecture" and Sec. 4.1: the shallow part of
VGG-16 (conv1_1-conv3_3) is shared by both views and by the edge branch, giving unary
features F^l and F^r at 1/4 resolution. No ImageNet weights exist here, so the backbone is
trained from scratch (``load_torchvision_vgg16`` accepts a torchvision state dict).

The ``strided`` stem (deviation, the ``quarter`` preset) keeps the three stages but gives each
one convolution, the first two of stride 2 in place of the pooling: conv1_2 at 1/2, conv2_2 and
conv3_3 at 1/4. It lets the network run on the camera's own pixels, and so match on 1/4 of the
camera, in the time VGG's full-size stage takes at half the camera's size.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from .layers import conv_relu

__all__ = [
    "VGGBackbone",
    "BackboneFeatures",
    "vgg_stage",
    "STEMS",
    "TORCHVISION_VGG16_LAYERS",
]

STEMS = ("vgg", "strided")

# torchvision vgg16().features indices of conv1_1..conv5_3.
TORCHVISION_VGG16_LAYERS = {
    "conv1": (0, 2),
    "conv2": (5, 7),
    "conv3": (10, 12, 14),
    "conv4": (17, 19, 21),
    "conv5": (24, 26, 28),
}


def vgg_stage(in_ch: int, out_ch: int, convs: int) -> nn.Sequential:
    """``convs`` 3x3 conv + ReLU layers of one VGG stage."""
    return nn.Sequential(*[conv_relu(in_ch if i == 0 else out_ch, out_ch) for i in range(convs)])


class BackboneFeatures(NamedTuple):
    conv1_2: torch.Tensor  # [B, c1, H, W] (strided stem: H/2, W/2)
    conv2_2: torch.Tensor  # [B, c2, H/2, W/2] (strided stem: H/4, W/4)
    conv3_3: torch.Tensor  # [B, c3, H/4, W/4]


class VGGBackbone(nn.Module):
    """VGG-16 conv1_1..conv3_3 with 2x2 max pooling between stages, or the strided stem."""

    def __init__(self, widths: tuple[int, int, int], stem: str = "vgg") -> None:
        super().__init__()
        if stem not in STEMS:
            raise ValueError(f"unknown backbone stem {stem!r}; expected one of {STEMS}")
        c1, c2, c3 = widths
        self.strided = stem == "strided"
        if self.strided:
            self.conv1 = conv_relu(3, c1, stride=2)
            self.conv2 = conv_relu(c1, c2, stride=2)
            self.conv3 = conv_relu(c2, c3)
        else:
            self.conv1 = vgg_stage(3, c1, 2)
            self.conv2 = vgg_stage(c1, c2, 2)
            self.conv3 = vgg_stage(c2, c3, 3)
        self.pool = nn.Identity() if self.strided else nn.MaxPool2d(2)
        self.half_width = c1 if self.strided else c2

    def forward(self, image: torch.Tensor) -> BackboneFeatures:
        conv1_2 = self.conv1(image)
        conv2_2 = self.conv2(self.pool(conv1_2))
        conv3_3 = self.conv3(self.pool(conv2_2))
        return BackboneFeatures(conv1_2, conv2_2, conv3_3)

    def half_scale(self, features: BackboneFeatures) -> torch.Tensor:
        """The stage on 1/2 of the input (``half_width`` channels): conv2_2, or the strided
        stem's conv1_2."""
        return features.conv1_2 if self.strided else features.conv2_2
