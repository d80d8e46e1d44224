# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""HED_beta edge sub-network on the left image.

Song et al., EdgeStereo, Sec. 3.4 and 4.1: VGG-16 conv1_1-conv5_3 (conv1-conv3 shared with
the stereo backbone), five side branches at conv1_2, conv2_2, conv3_3, conv4_3 and conv5_3,
each two 3x3 convolutions, an upsampling layer and a 1x1 convolution to a side edge map. The
upsampled side features, concatenated, are the edge feature F_e; the side maps are fused by a
1x1 convolution into the edge probability map. Both are full size.

Deviation (the ``quarter`` preset): three stages, the sides at conv1_2, conv2_2 and conv3_3 of the
shared backbone alone, without conv4 and conv5; on the strided stem the maps are fused on its
finest grid, 1/2 of the input.

F_e is consumed at many scales (1/4 for F_m, every residual-pyramid scale); ``EdgeCues.feature``
resizes each side feature straight from its own resolution to the requested one instead of
materialising the full-size concatenation first, and hands back the parts, so each consumer
concatenates them once together with its other inputs.
"""

from __future__ import annotations

import torch
from torch import nn

from .backbone import BackboneFeatures, vgg_stage
from .layers import conv_relu, resize, spatial_size

__all__ = ["HEDBeta", "EdgeCues"]


class EdgeCues:
    """Side features and edge maps of one forward pass of HED_beta."""

    def __init__(
        self,
        side_features: list[torch.Tensor],
        side_logits: list[torch.Tensor],
        fused_logits: torch.Tensor,
    ) -> None:
        self.side_features = side_features  # one map per stage, finest first
        self.side_logits = side_logits  # one [B, 1, h, w] logit per stage, on conv1_2's grid
        self.fused_logits = fused_logits  # [B, 1, h, w]
        self._features: dict[tuple[int, int], list[torch.Tensor]] = {}

    @property
    def probability(self) -> torch.Tensor:
        return torch.sigmoid(self.fused_logits)

    def feature(self, size: tuple[int, int]) -> list[torch.Tensor]:
        """F_e at ``size`` as its resized side features, in channel order
        (computed once per size)."""
        if size not in self._features:
            self._features[size] = [resize(f, size) for f in self.side_features]
        return self._features[size]

    def edge_map(self, size: tuple[int, int]) -> torch.Tensor:
        return resize(self.probability, size)


class HEDBeta(nn.Module):
    """Edge branch: conv4/conv5 stages beyond the shared backbone (``stages`` 5) and one side
    branch per stage."""

    def __init__(
        self, backbone_widths: tuple[int, int, int, int, int], side_width: int, stages: int = 5
    ) -> None:
        super().__init__()
        if stages not in (3, 5):
            raise ValueError(f"HED_beta has 3 or 5 stages (without or with conv4, conv5): {stages}")
        c1, c2, c3, c4, c5 = backbone_widths
        self.side_width = side_width
        self.stages = stages
        self.pool = nn.MaxPool2d(2)
        deep = stages == 5
        self.conv4 = vgg_stage(c3, c4, 3) if deep else None
        self.conv5 = vgg_stage(c4, c5, 3) if deep else None
        self.side_convs = nn.ModuleList(
            nn.Sequential(conv_relu(c, side_width), conv_relu(side_width, side_width))
            for c in (c1, c2, c3, c4, c5)[:stages]
        )
        self.side_outputs = nn.ModuleList(nn.Conv2d(side_width, 1, 1) for _ in range(stages))
        self.fuse = nn.Conv2d(stages, 1, 1)
        self.start_fuse_as_mean()

    def start_fuse_as_mean(self) -> None:
        """The fused map starts as the mean of the side logits."""
        nn.init.constant_(self.fuse.weight, 1.0 / self.stages)
        if self.fuse.bias is not None:
            nn.init.zeros_(self.fuse.bias)

    @property
    def feature_channels(self) -> int:
        return self.stages * self.side_width

    def forward(self, features: BackboneFeatures) -> EdgeCues:
        stages = [features.conv1_2, features.conv2_2, features.conv3_3]
        if self.conv4 is not None and self.conv5 is not None:
            stages.append(self.conv4(self.pool(features.conv3_3)))
            stages.append(self.conv5(self.pool(stages[-1])))
        full = spatial_size(features.conv1_2)
        side_features = [side(x) for side, x in zip(self.side_convs, stages)]
        # 1x1 conv and bilinear upsampling commute; applying the 1x1 first is the cheap order.
        side_logits = [resize(out(f), full) for out, f in zip(self.side_outputs, side_features)]
        fused = self.fuse(torch.cat(side_logits, dim=1))
        return EdgeCues(side_features, side_logits, fused)
