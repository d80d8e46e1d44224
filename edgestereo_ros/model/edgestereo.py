"""EdgeStereo and CP-RPN: composition of the network pieces.

Song et al., EdgeStereo, Sec. 3 (Fig. 2). CP-RPN is the same network without the edge branch.

Deviation (``cost_prior``, on in the ``lite`` preset): a soft-argmin disparity read from the
correlation volume through a 1x1 convolution is fed, resized, to F_m and to every
residual-pyramid scale, with its own L1 term. Trained from scratch on a CPU the plain design
sits for hundreds of iterations on the "predict the mean disparity" plateau; this cue removes
it. The ``paper`` preset leaves it off.

Deviation (``leaky_relu_slope``, 0.1 in the ``lite`` preset): every ReLU becomes a LeakyReLU,
as in DispNet. Trained from scratch without normalisation layers, most ReLU units of the CPU
widths died (held-out activity: 4-13 % of units in the encoder and the residual pyramid), and the
finest estimation blocks learned to output nothing.

Deviation (``local_cost_radius``, 4 in the ``lite`` preset, read at ``local_cost_scales``):
the estimation blocks at 1/8 and 1/4 also see the matching cost of the normalised conv3_3
features (average-pooled to 1/8) at 2r + 1 shifts around the upsampled estimate u(d_{s+1}),
and a 1/2 block, where the pyramid has one, that of the normalised conv2_2 features. Sec. 3.3
refines with photometric warping errors only; trained here, the refinement of the 1/8
estimate by the finer scales was small (Motorcycle EPE 3.17 -> 2.88 px) while the features'
own cue is what a residual needs.

Deviation (``finest_scale``, 4 in the ``lite`` preset): the residual pyramid stops at 1/4 and
its estimate is upsampled bilinearly (values scaled alike) to full size, or refined on the
camera's grid (below). Trained at the CPU widths, a full-size block (4 channels) improved
Motorcycle EPE by 0.016 px at the default scale while taking a fifth of the network's time; at
the default scale the 1/2 block lay on the grid of the camera refinement's 1/4 scale and took
16 % of the predictor's time for what the refinement, matching on the camera's pixels, redoes.

Deviation (``camera_refinement``, on in the ``lite`` preset): two more residual scales at 1/4
and 1/2 of the camera image, with their own features of it (model/camera_refinement.py), run
while the network's finest estimate is coarser than 1/2 of the camera
(``EdgeStereoConfig.refines_camera_grid_at``): for ``lite``, whose network stops at 1/4, at every
``inference_scale``; for a network to 1/2 (stage Q and before) only below 1.0.

Deviation (both presets): features are L2-normalised per pixel before the correlation, so F_c
holds cosine similarities. Without pretrained features, raw products of ReLU features track
feature magnitude rather than similarity, and matching is not learned in a CPU budget.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn.functional as F
from torch import nn

from .backbone import VGGBackbone
from .camera_refinement import CameraRefinement
from .config import EdgeStereoConfig
from .context_pyramid import ContextPyramid
from .correlation import correlation_1d, local_correlation, soft_argmin, unit_features
from .edge_branch import EdgeCues, HEDBeta
from .layers import conv_relu, resize_disparity
from .padding import InputPadder
from .residual_pyramid import Encoder, ResidualPyramid

__all__ = ["EdgeStereo", "StereoOutput", "IMAGE_MEAN", "IMAGE_STD"]

IMAGE_MEAN = (0.485, 0.456, 0.406)  # ImageNet statistics, as torchvision VGG-16 expects
IMAGE_STD = (0.229, 0.224, 0.225)
SCALES = 7  # 1/64 .. 1/1


@dataclass
class StereoOutput:
    """``disparity`` [B,1,H,W] >= 0 in input pixels; ``edge`` [B,1,H,W] in [0,1] or None.

    Refined on camera images, ``disparity`` has their size and ``edge`` the network input's.

    Training mode adds ``disparities`` (the per-scale maps from 1/64 to 1/``finest_scale``,
    coarsest first, each in its own pixel units, on the padded input's grid), ``edge_logits`` (five
    side maps then the fused map, full size), ``cost_prior`` (soft-argmin disparity at 1/4, in
    1/4-scale pixels) and ``refinements`` (the camera refinement's estimates at 1/4 and 1/2 of the
    camera, in their own units).
    """

    disparity: torch.Tensor
    edge: Optional[torch.Tensor]
    disparities: Optional[list[torch.Tensor]] = None
    edge_logits: Optional[list[torch.Tensor]] = None
    cost_prior: Optional[torch.Tensor] = None
    refinements: Optional[list[torch.Tensor]] = None


def _pyramid_index(denominator: int) -> int:
    """Residual-pyramid index (0 = 1/64 ... 6 = 1/1) of the scale 1/``denominator``."""
    return SCALES - denominator.bit_length()


def _use_leaky_relu(model: nn.Module, slope: float) -> None:
    """Replace every nn.ReLU inside ``model`` by an in-place LeakyReLU of
    negative slope ``slope``."""
    for parent in model.modules():
        for name, child in parent.named_children():
            if isinstance(child, nn.ReLU):
                setattr(parent, name, nn.LeakyReLU(slope, inplace=True))


class EdgeStereo(nn.Module):
    """Multi-task stereo network; ``config.edge`` False gives CP-RPN."""

    def __init__(self, config: EdgeStereoConfig) -> None:
        super().__init__()
        self.config = config
        c1, c2, c3, _, _ = config.backbone
        d = config.max_displacement + 1
        self.backbone = VGGBackbone((c1, c2, c3))
        self.reduce = conv_relu(c3, config.reduced_width)  # F_r^l
        self.edge_branch = HEDBeta(config.backbone, config.edge_side_width) if config.edge else None
        edge_ch = self.edge_branch.feature_channels if config.edge else 0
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
        self.scales = config.refined_scales  # 1/64 .. 1/finest_scale, one decoder width each
        # 1/64 .. 1/4, then 1/2, 1/1
        skip_channels = (list(config.encoder[::-1]) + [c2, c1])[: self.scales]
        cue_ch = (edge_ch + 1 if config.edge else 0) + prior_ch
        read_at = (
            {_pyramid_index(s) for s in config.local_cost_scales}
            if config.local_cost_radius
            else set()
        )
        matching_ch = [
            2 * config.local_cost_radius + 1 if i in read_at else 0 for i in range(self.scales)
        ]
        self.residual_pyramid = ResidualPyramid(skip_channels, cue_ch, config.decoder, matching_ch)
        self.camera_refinement = (
            CameraRefinement(config.camera_refinement, config.camera_refinement_radii, config.edge)
            if config.camera_refinement
            else None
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
            outputs |= {
                self.camera_refinement.block_quarter.out,
                self.camera_refinement.block_half.out,
            }
        for module in self.modules():
            if (
                isinstance(module, nn.Conv2d)
                and module not in outputs
                and module is not self.prior_logits
            ):
                nn.init.kaiming_normal_(
                    module.weight, a=self.config.leaky_relu_slope, nonlinearity="leaky_relu"
                )
                nn.init.zeros_(module.bias)
        if self.edge_branch is not None:
            nn.init.constant_(self.edge_branch.fuse.weight, 0.2)
        if self.prior_logits is not None:
            d = self.prior_logits.in_channels
            with torch.no_grad():
                self.prior_logits.weight.copy_(torch.eye(d).view(d, d, 1, 1) * 10.0)

    def detect_edges(self, left: torch.Tensor) -> EdgeCues:
        """HED_beta alone on [B, 3, H, W] RGB in [0, 1] (training phase 1); H, W multiples of 64."""
        if self.edge_branch is None:
            raise ValueError("this network is CP-RPN (edge=False): it has no edge branch")
        return self.edge_branch(self.backbone(self._normalize(left)))

    def _normalize(self, image: torch.Tensor) -> torch.Tensor:
        """ImageNet normalisation, (x - mean) / std, as VGG-16 expects."""
        return torch.addcmul(self.shift, image, self.scale)

    def _local_cost(self, unit: torch.Tensor, conv2_2: torch.Tensor, b: int):
        """``matching(i, disp)`` for the residual pyramid: the local correlation of unit features
        (both views stacked on the batch) at the configured scales: conv3_3 average-pooled at
        1/8, conv3_3 at 1/4, conv2_2 at 1/2."""
        sources = {
            8: lambda: unit_features(F.avg_pool2d(unit, 2)),
            4: lambda: unit,
            2: lambda: unit_features(conv2_2),
        }
        by_scale = {_pyramid_index(s): sources[s]() for s in self.config.local_cost_scales}
        radius = self.config.local_cost_radius

        def matching(i: int, disp: torch.Tensor) -> list[torch.Tensor]:
            features = by_scale.get(i)
            return (
                []
                if features is None
                else [local_correlation(features[:b], features[b:], disp, radius)]
            )

        return matching

    def forward(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        camera_left: Optional[torch.Tensor] = None,
        camera_right: Optional[torch.Tensor] = None,
    ) -> StereoOutput:
        """``left``/``right``: [B, 3, H, W] RGB in [0, 1], any H and W.
        ``camera_left``/``camera_right``: the same views at the camera's size, when
        ``left``/``right`` are them shrunk; the camera refinement, if the network has one, runs on
        them (and only when they are given)."""
        if left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3:
            raise ValueError(
                f"expected two [B, 3, H, W] tensors of one shape, got {tuple(left.shape)} and "
                f"{tuple(right.shape)}"
            )
        refine = (
            self.camera_refinement is not None
            and camera_left is not None
            and camera_right is not None
        )
        if refine and (
            camera_left.shape != camera_right.shape or camera_left.shape[:2] != left.shape[:2]
        ):
            raise ValueError(
                "expected two camera images [B, 3, H, W] of one shape, got "
                f"{tuple(camera_left.shape)} and {tuple(camera_right.shape)}"
            )
        padder = InputPadder(left.shape[-2], left.shape[-1])
        b = left.shape[0]
        # siamese: both views in one batch
        (pair,) = padder.pad(self._normalize(torch.cat((left, right), dim=0)))
        left, right = pair[:b], pair[b:]

        feats = self.backbone(pair)
        feats_left = type(feats)(*(f[:b] for f in feats))
        unit = unit_features(feats.conv3_3)
        # F_c [B, 41, H/4, W/4]
        cost = correlation_1d(unit[:b], unit[b:], self.config.max_displacement)
        size_s4 = tuple(feats_left.conv3_3.shape[-2:])

        edges: Optional[EdgeCues] = (
            self.edge_branch(feats_left) if self.edge_branch is not None else None
        )
        prior_s4 = soft_argmin(self.prior_logits(cost)) if self.prior_logits is not None else None

        mixed_inputs = [self.reduce(feats_left.conv3_3), cost]  # F_r^l, F_c
        if edges is not None:
            mixed_inputs += edges.feature(size_s4)
        if prior_s4 is not None:
            mixed_inputs.append(prior_s4)
        scene_prior = self.context_pyramid(self.mix(torch.cat(mixed_inputs, dim=1)))

        skips = (self.encoder(scene_prior)[::-1] + [feats_left.conv2_2, feats_left.conv1_2])[
            : self.scales
        ]

        def cues(size: tuple[int, int]) -> list[torch.Tensor]:
            parts = []
            if edges is not None:
                parts += [*edges.feature(size), edges.edge_map(size)]
            if prior_s4 is not None:
                parts.append(resize_disparity(prior_s4, size))
            return parts

        matching = (
            self._local_cost(unit, feats.conv2_2, b) if self.config.local_cost_radius else None
        )

        left_pyr, right_pyr = [left], [right]
        for _ in range(SCALES - 1):
            left_pyr.append(F.avg_pool2d(left_pyr[-1], 2))
            right_pyr.append(F.avg_pool2d(right_pyr[-1], 2))
        disparities = self.residual_pyramid(
            skips, cues, left_pyr[::-1][: self.scales], right_pyr[::-1][: self.scales], matching
        )

        edge = padder.unpad(edges.probability) if edges is not None else None
        refinements = None
        if not refine:
            disparity = padder.unpad(
                resize_disparity(disparities[-1], tuple(left.shape[-2:]))
            ).clamp(min=0.0)
        else:
            refinements = self.camera_refinement(
                camera_left, camera_right, padder.unpad_coarse(disparities[-1]), edge
            )
            disparity = resize_disparity(refinements[-1], tuple(camera_left.shape[-2:])).clamp(
                min=0.0
            )
        if not self.training:
            return StereoOutput(disparity, edge)
        edge_logits = edges.side_logits + [edges.fused_logits] if edges is not None else None
        return StereoOutput(disparity, edge, disparities, edge_logits, prior_s4, refinements)
