# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""EdgeStereo and CP-RPN: composition of the network pieces.

Song et al., EdgeStereo, Sec. 3 (Fig. 2). CP-RPN is the same network without the edge branch.
The deviations below, trained without ImageNet weights on two CPU cores, are measured in
docs/MODEL.md ("Deviations from the paper, and why"); the ``paper`` preset has none but the last.

- ``cost_prior`` (lite): a soft-argmin disparity read from the correlation volume through a 1x1
  convolution feeds F_m and every residual-pyramid scale, with its own L1 term, so that training
  from scratch leaves the "predict the mean disparity" plateau.
- ``leaky_relu_slope`` (lite, 0.1): LeakyReLU instead of ReLU, as in DispNet: without
  normalisation layers most ReLU units of the CPU widths died.
- ``local_cost_radius`` at ``local_cost_scales`` (lite): the estimation blocks at 1/8 and 1/4 also
  see the matching cost of the normalised conv3_3 features at 2r + 1 shifts around u(d_{s+1})
  (a 1/2 block that of conv2_2): a residual needs the features' own cue, not only Sec. 3.3's
  photometric warping errors.
- ``finest_scale`` (lite, 4): the residual pyramid stops at 1/4 and its estimate is upsampled
  bilinearly, or refined on the camera's grid: the finer blocks cost more than they gave.
- ``camera_refinement`` (lite): two more residual scales at 1/4 and 1/2 of the camera image, on
  features of its own pixels (model/camera_refinement.py), while the network's finest estimate
  is coarser than 1/2 of the camera (``EdgeStereoConfig.refines_camera_grid_at``).
- ``convex_upsampling`` (trained on its own, on the frozen network): d_2 reaches the camera grid
  by an image-guided convex combination of its neighbours instead of bilinearly
  (model/convex_upsampling.py).
- ``confidence_head`` (trained on its own, on the frozen network): a per-pixel confidence from
  the camera refinement's cues (model/confidence.py); not part of the paper.
- ``backbone_stem`` "strided", ``edge_stages`` 3, ``decoder_depth`` 1, no ``geometry`` (quarter):
  the network runs on the camera's own pixels and matches on 1/4 of them, in about S's time; its
  pyramid ends at 1/2 and ``convex_upsampling`` takes that d_2 to the camera (model/backbone.py,
  model/residual_pyramid.py).
- Every preset: features are L2-normalised per pixel before the correlation (F_c holds cosine
  similarities): without pretrained features, raw products track feature magnitude.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

from .backbone import VGGBackbone
from .camera_refinement import CameraRefinement
from .confidence import ConfidenceHead
from .config import EdgeStereoConfig
from .context_pyramid import ContextPyramid
from .convex_upsampling import ConvexUpsampling
from .correlation import correlation_1d, local_correlation, soft_argmin, unit_features
from .edge_branch import EdgeCues, HEDBeta
from .layers import conv_relu, resize, resize_disparity, spatial_size
from .padding import InputPadder
from .residual_pyramid import Encoder, ResidualPyramid

__all__ = ["EdgeStereo", "StereoOutput", "IMAGE_MEAN", "IMAGE_STD"]

IMAGE_MEAN = (0.485, 0.456, 0.406)  # ImageNet statistics, as torchvision VGG-16 expects
IMAGE_STD = (0.229, 0.224, 0.225)


@dataclass
class StereoOutput:
    """``disparity`` [B,1,H,W] >= 0 in input pixels; ``edge`` [B,1,H,W] in [0,1] or None.

    Refined on camera images, ``disparity`` has their size and ``edge`` the network input's.

    Training mode adds ``padding_multiple`` (the input is padded to multiples of it, the
    ``coarsest_scale``), ``disparities`` (the per-scale maps from 1/``coarsest_scale`` to
    1/``finest_scale``, coarsest first, each in its own pixel units, on the padded input's grid,
    then the convex upsampling's map on that full grid where it follows the pyramid),
    ``edge_logits`` (a side map per HED_beta stage, then the fused map, on conv1_2's grid),
    ``cost_prior`` (soft-argmin disparity at 1/4, in 1/4-scale pixels) and ``refinements`` (the
    camera refinement's estimates at 1/4 and 1/2 of the camera, 1/4 alone without a 1/2 step, in
    their own units).

    ``confidence`` [B,1,H,W] in [0,1] at the camera's size, and in training mode
    ``confidence_logits`` on 1/2 of it, come from the confidence head when the forward asked for
    them and the camera refinement ran.
    """

    disparity: torch.Tensor
    edge: torch.Tensor | None
    disparities: list[torch.Tensor] | None = None
    edge_logits: list[torch.Tensor] | None = None
    cost_prior: torch.Tensor | None = None
    refinements: list[torch.Tensor] | None = None
    confidence: torch.Tensor | None = None
    confidence_logits: torch.Tensor | None = None
    padding_multiple: int | None = None


def _pyramid_index(denominator: int, coarsest: int) -> int:
    """Residual-pyramid index (0 = 1/``coarsest`` ... ) of the scale 1/``denominator``."""
    return coarsest.bit_length() - denominator.bit_length()


def _use_leaky_relu(model: nn.Module, slope: float) -> None:
    """Replace every nn.ReLU inside ``model`` by an in-place LeakyReLU of
    negative slope ``slope``."""
    for parent in model.modules():
        for name, child in parent.named_children():
            if isinstance(child, nn.ReLU):
                setattr(parent, name, nn.LeakyReLU(slope, inplace=True))


class EdgeStereo(nn.Module):
    """Multi-task stereo network; ``config.edge`` False gives CP-RPN."""

    scale: torch.Tensor  # buffers: the input normalisation, x * scale + shift
    shift: torch.Tensor

    def __init__(self, config: EdgeStereoConfig) -> None:
        super().__init__()
        self.config = config
        c1, c2, c3, _, _ = config.backbone
        d = config.max_displacement + 1
        self.backbone = VGGBackbone((c1, c2, c3), config.backbone_stem)
        self.reduce = conv_relu(c3, config.reduced_width)  # F_r^l
        self.edge_branch = (
            HEDBeta(config.backbone, config.edge_side_width, config.edge_stages)
            if config.edge
            else None
        )
        edge_ch = self.edge_branch.feature_channels if self.edge_branch is not None else 0
        self.prior_logits = nn.Conv2d(d, d, 1, bias=False) if config.cost_prior else None
        prior_ch = 1 if config.cost_prior else 0
        # F_m
        self.mix = conv_relu(
            config.reduced_width + d + edge_ch + prior_ch, config.mixed_width, kernel=1
        )
        self.context_pyramid = ContextPyramid(
            config.context_pyramid, config.mixed_width, config.context_width
        )
        self.encoder = Encoder(self.context_pyramid.out_channels, config.encoder)
        # 1/coarsest_scale .. 1/finest_scale, one decoder width each
        self.scales = config.refined_scales
        # 1/coarsest_scale .. 1/4, then 1/2, 1/1
        skip_channels = (list(config.encoder[::-1]) + [self.backbone.half_width, c1])[: self.scales]
        cue_ch = (edge_ch + 1 if config.edge else 0) + prior_ch
        read_at = (
            {_pyramid_index(s, config.coarsest_scale) for s in config.local_cost_scales}
            if config.local_cost_radius
            else set()
        )
        matching_ch = [
            2 * config.local_cost_radius + 1 if i in read_at else 0 for i in range(self.scales)
        ]
        self.residual_pyramid = ResidualPyramid(
            skip_channels,
            cue_ch,
            config.decoder,
            matching_ch,
            config.decoder_depth,
            config.geometry,
        )
        self.camera_refinement = (
            CameraRefinement(
                config.camera_refinement,
                config.camera_refinement_radii,
                config.edge,
                config.camera_refinement_steps,
                config.camera_refinement_search,
                config.camera_refinement_half_depth,
            )
            if config.camera_refinement
            else None
        )
        self.confidence_head = (
            ConfidenceHead(config.camera_refinement_radii, config.confidence_head)
            if config.confidence_head
            else None
        )
        self.convex_upsampling = (
            ConvexUpsampling(config.convex_upsampling) if config.convex_upsampling else None
        )
        if config.leaky_relu_slope > 0:
            _use_leaky_relu(self, config.leaky_relu_slope)
        self._init_weights()
        std = torch.tensor(IMAGE_STD).view(1, 3, 1, 1)
        # (x - mean) / std = x * scale + shift, one pass
        self.register_buffer("scale", 1.0 / std, persistent=False)
        self.register_buffer(
            "shift", -torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1) / std, persistent=False
        )

    def _init_weights(self) -> None:
        """He initialisation for the ReLU convolutions (no pretrained backbone exists here); the
        residual-pyramid outputs start at zero and the cost-prior logits at 10 x identity."""
        outputs = {block.out for block in self.residual_pyramid.blocks}
        if self.camera_refinement is not None:
            outputs |= set(self.camera_refinement.output_convolutions())
        for module in self.modules():
            if (
                isinstance(module, nn.Conv2d)
                and module not in outputs
                and module is not self.prior_logits
            ):
                nn.init.kaiming_normal_(
                    module.weight, a=self.config.leaky_relu_slope, nonlinearity="leaky_relu"
                )
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
        if self.edge_branch is not None:
            self.edge_branch.start_fuse_as_mean()
        if self.prior_logits is not None:
            d = self.prior_logits.in_channels
            with torch.no_grad():
                self.prior_logits.weight.copy_(torch.eye(d).view(d, d, 1, 1) * 10.0)
        if self.convex_upsampling is not None:
            self.convex_upsampling.start_as_bilinear()

    def detect_edges(self, left: torch.Tensor) -> EdgeCues:
        """HED_beta alone on [B, 3, H, W] RGB in [0, 1] (training phase 1); H, W multiples of
        ``coarsest_scale``."""
        if self.edge_branch is None:
            raise ValueError("this network is CP-RPN (edge=False): it has no edge branch")
        return self.edge_branch(self.backbone(self._normalize(left)))

    def _normalize(self, image: torch.Tensor) -> torch.Tensor:
        """ImageNet normalisation, (x - mean) / std, as VGG-16 expects."""
        return torch.addcmul(self.shift, image, self.scale)

    def _local_cost(
        self, unit: torch.Tensor, half: torch.Tensor, b: int
    ) -> Callable[[int, torch.Tensor], list[torch.Tensor]]:
        """``matching(i, disp)`` for the residual pyramid: the local correlation of unit features
        (both views stacked on the batch) at the configured scales: conv3_3 average-pooled at
        1/8, conv3_3 at 1/4, the backbone's 1/2 stage (``VGGBackbone.half_scale``) at 1/2."""
        sources = {
            8: lambda: unit_features(F.avg_pool2d(unit, 2)),
            4: lambda: unit,
            2: lambda: unit_features(half),
        }
        coarsest = self.config.coarsest_scale
        by_scale = {
            _pyramid_index(s, coarsest): sources[s]() for s in self.config.local_cost_scales
        }
        radius = self.config.local_cost_radius

        def matching(i: int, disp: torch.Tensor) -> list[torch.Tensor]:
            features = by_scale.get(i)
            return (
                []
                if features is None
                else [local_correlation(features[:b], features[b:], disp, radius)]
            )

        return matching

    def _image_pyramids(
        self, left: torch.Tensor, right: torch.Tensor
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Both views average-pooled from the coarsest to the pyramid's finest scale, for the
        warps."""
        left_pyr, right_pyr = [left], [right]
        for _ in range(self.config.coarsest_scale.bit_length() - 1):
            left_pyr.append(F.avg_pool2d(left_pyr[-1], 2))
            right_pyr.append(F.avg_pool2d(right_pyr[-1], 2))
        return left_pyr[::-1][: self.scales], right_pyr[::-1][: self.scales]

    def _to_camera_grid(
        self, disparity: torch.Tensor, camera_left: torch.Tensor, edge: torch.Tensor | None
    ) -> torch.Tensor:
        """The refinement's last estimate (d_2, or d_4 without a 1/2 step), or the pyramid's d_2
        without a refinement, upsampled to the camera's size: convex where the network has the
        module (it reads d_2)."""
        if self.convex_upsampling is None:
            return resize_disparity(disparity, spatial_size(camera_left))
        return self.convex_upsampling(disparity, camera_left, edge)

    def forward(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        camera_left: torch.Tensor | None = None,
        camera_right: torch.Tensor | None = None,
        confidence: bool = False,
    ) -> StereoOutput:
        """``left``/``right``: [B, 3, H, W] RGB in [0, 1], any H and W.
        ``camera_left``/``camera_right``: the same views at the camera's size, when
        ``left``/``right`` are them shrunk; the camera refinement, if the network has one, runs on
        them (and only when they are given). ``confidence``: run the confidence head too, where
        the network has one and the refinement ran."""
        if left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3:
            raise ValueError(
                f"expected two [B, 3, H, W] tensors of one shape, got {tuple(left.shape)} and "
                f"{tuple(right.shape)}"
            )
        camera = (
            (camera_left, camera_right)
            if self.camera_refinement is not None
            and camera_left is not None
            and camera_right is not None
            else None
        )
        if camera is not None and (
            camera[0].shape != camera[1].shape or camera[0].shape[:2] != left.shape[:2]
        ):
            raise ValueError(
                "expected two camera images [B, 3, H, W] of one shape, got "
                f"{tuple(camera[0].shape)} and {tuple(camera[1].shape)}"
            )
        padder = InputPadder(left.shape[-2], left.shape[-1], self.config.coarsest_scale)
        b = left.shape[0]
        # siamese: both views in one batch
        (image_pair,) = padder.pad(torch.cat((left, right), dim=0))
        pair = self._normalize(image_pair)
        left, right = pair[:b], pair[b:]

        feats = self.backbone(pair)
        feats_left = type(feats)(*(f[:b] for f in feats))
        unit = unit_features(feats.conv3_3)
        # F_c [B, 41, H/4, W/4]
        cost = correlation_1d(unit[:b], unit[b:], self.config.max_displacement)
        size_s4 = spatial_size(feats_left.conv3_3)

        edges: EdgeCues | None = (
            self.edge_branch(feats_left) if self.edge_branch is not None else None
        )
        prior_s4 = soft_argmin(self.prior_logits(cost)) if self.prior_logits is not None else None

        mixed_inputs = [self.reduce(feats_left.conv3_3), cost]  # F_r^l, F_c
        if edges is not None:
            mixed_inputs += edges.feature(size_s4)
        if prior_s4 is not None:
            mixed_inputs.append(prior_s4)
        scene_prior = self.context_pyramid(self.mix(torch.cat(mixed_inputs, dim=1)))

        skips = (
            self.encoder(scene_prior)[::-1]
            + [self.backbone.half_scale(feats_left), feats_left.conv1_2]
        )[: self.scales]

        def cues(size: tuple[int, int]) -> list[torch.Tensor]:
            parts = []
            if edges is not None:
                parts += [*edges.feature(size), edges.edge_map(size)]
            if prior_s4 is not None:
                parts.append(resize_disparity(prior_s4, size))
            return parts

        matching = (
            self._local_cost(unit, self.backbone.half_scale(feats), b)
            if self.config.local_cost_radius
            else None
        )

        pyramids = self._image_pyramids(left, right) if self.config.geometry else (None, None)
        disparities = self.residual_pyramid(skips, cues, *pyramids, matching)

        edge = padder.unpad(edges.edge_map(spatial_size(left))) if edges is not None else None
        refinements = logits = conf = None
        if self.camera_refinement is None and self.convex_upsampling is not None:
            # the pyramid's d_2 to the input grid (quarter); supervised with the scales
            upsampled = self._to_camera_grid(
                disparities[-1], image_pair[:b], edges.probability if edges is not None else None
            )
            disparities = disparities + [upsampled]
            disparity = padder.unpad(upsampled).clamp(min=0.0)
        elif camera is None or self.camera_refinement is None:
            disparity = padder.unpad(resize_disparity(disparities[-1], spatial_size(left))).clamp(
                min=0.0
            )
        else:
            refinement = self.camera_refinement(*camera, padder.unpad_coarse(disparities[-1]), edge)
            refinements = refinement.estimates
            disparity = self._to_camera_grid(refinements[-1], camera[0], edge).clamp(min=0.0)
            if confidence and self.confidence_head is not None:
                logits = self.confidence_head(refinement, *camera, edge)
                conf = resize(torch.sigmoid(logits), spatial_size(camera[0]))
        if not self.training:
            return StereoOutput(disparity, edge, confidence=conf)
        edge_logits = edges.side_logits + [edges.fused_logits] if edges is not None else None
        return StereoOutput(
            disparity,
            edge,
            disparities,
            edge_logits,
            prior_s4,
            refinements,
            conf,
            logits,
            self.config.coarsest_scale,
        )
