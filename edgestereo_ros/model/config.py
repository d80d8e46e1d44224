# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Architecture presets as frozen dataclasses; a preset travels inside every weights file.

Song et al., EdgeStereo (ACCV 2018), Sec. 4.1 "Model Specifications".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["EdgeStereoConfig", "PRESETS", "preset_config", "LOCAL_COST_SCALES"]

LOCAL_COST_SCALES = (8, 4, 2)  # 1/8 and 1/4 from conv3_3 features, 1/2 from conv2_2


@dataclass(frozen=True)
class EdgeStereoConfig:
    """Widths and switches of one EdgeStereo / CP-RPN network.

    ``backbone`` holds the VGG-16 stage widths conv1..conv5 (conv4 and conv5 exist only in
    the HED_beta edge branch). ``encoder`` holds the widths at 1/4, 1/8, 1/16, 1/32 and 1/64
    (to 1/32 with ``coarsest_scale`` 32); ``decoder`` the estimation-block widths of the residual
    pyramid from the coarsest scale to its finest, 1/``finest_scale``: from 1/64, 7 widths to
    full size (S = 7 scales, as in the paper), 6 to 1/2 or 5 to 1/4, whose estimate is then
    upsampled bilinearly (or refined on the camera's grid, ``camera_refinement``).
    """

    preset: str = "lite"
    backbone: tuple[int, int, int, int, int] = (8, 12, 24, 32, 32)
    # "vgg" = VGG-16's stages with pooling; "strided" = one convolution a stage, stride 2, 2, 1
    # (deviation: model/backbone.py)
    backbone_stem: str = "vgg"
    reduced_width: int = 16
    mixed_width: int = 32
    edge: bool = True
    edge_side_width: int = 2
    # 5 = HED_beta's side branches at conv1..conv5; 3 = at conv1..conv3 (model/edge_branch.py)
    edge_stages: int = 5
    context_pyramid: str = "P-2_4_8_16"
    context_width: int = 8
    encoder: tuple[int, ...] = (32, 48, 64, 96, 128)
    # 64 = the encoder reaches 1/64 (Sec. 4.1); 32 = it stops at 1/32, so inputs are padded to
    # multiples of 32 only (640x480 not at all)
    coarsest_scale: int = 64
    decoder: tuple[int, ...] = (64, 48, 32, 24, 32, 12, 4)
    # the 3x3 layers of every estimation block before its output (four in Sec. 4.1)
    decoder_depth: int = 4
    # True = the warping constraints of Sec. 3.3 at every scale; False = u(d) alone of them
    # (deviation: model/residual_pyramid.py)
    geometry: bool = True
    max_displacement: int = 40
    cost_prior: bool = True
    local_cost_radius: int = 0  # > 0: local correlation around u(d_{s+1}) at 2r+1 shifts
    # where it is read: 1/8, 1/4 (conv3_3), 1/2 (conv2_2)
    local_cost_scales: tuple[int, ...] = (8, 4)
    # 1 = the pyramid refines up to full size (paper); 2 or 4 = it stops at 1/2 or 1/4
    finest_scale: int = 1
    # 0 = ReLU as in the paper; > 0 = LeakyReLU with this negative slope
    leaky_relu_slope: float = 0.0
    # () = none; (f_2, f_4, r_4 block, r_2 block) widths of CameraRefinement
    camera_refinement: tuple[int, ...] = ()
    # local-cost radii at 1/4 and 1/2 of the camera
    camera_refinement_radii: tuple[int, int] = (4, 1)
    # residual steps at 1/4 and 1/2 of the camera (1 each = one block per scale; 0 at 1/2 = d_4
    # upsampled to the camera, the 1/2 step's time spent elsewhere: model/camera_refinement.py)
    camera_refinement_steps: tuple[int, int] = (1, 1)
    # 0 = none; > 0 = the 1/4 steps also see the best match over d = 0..this many cells of a
    # full-range correlation on 1/4 of the camera (deviation: model/camera_refinement.py)
    camera_refinement_search: int = 0
    # 1 = f_2 is one stride-2 convolution of the camera image; n > 1 adds n - 1 residual blocks
    # of two 3x3 convolutions at 1/2, each starting at zero (deviation: camera_refinement.py)
    camera_refinement_half_depth: int = 1
    # 0 = none; > 0 = hidden width of the ConfidenceHead on the camera refinement's cues
    confidence_head: int = 0
    # 0 = d_2 upsampled bilinearly; > 0 = hidden width of ConvexUpsampling to the camera grid,
    # from the camera refinement's d_2 or, without one, from the pyramid's own 1/2 estimate
    convex_upsampling: int = 0
    # 0 = none; > 0 = radius (camera px) of the image-guided weighted median that the predictor
    # runs near the disparity's steps (deviation: model/weighted_median.py)
    step_median: int = 0
    inference_scale: float = 0.75

    def __post_init__(self) -> None:
        if self.finest_scale not in (1, 2, 4):
            raise ValueError(
                "finest_scale must be 1 (refine up to full size), 2 or 4 (stop at 1/2 or 1/4), "
                f"got {self.finest_scale}"
            )
        if self.coarsest_scale not in (32, 64):
            raise ValueError(f"coarsest_scale must be 32 or 64, got {self.coarsest_scale}")
        scales, stages = self.refined_scales, self.coarsest_scale.bit_length() - 2
        if len(self.backbone) != 5 or len(self.encoder) != stages or len(self.decoder) != scales:
            raise ValueError(
                f"EdgeStereoConfig expects 5 backbone widths (conv1..conv5), {stages} encoder "
                f"widths (1/4..1/{self.coarsest_scale}) and {scales} decoder widths "
                f"(1/{self.coarsest_scale}..1/{self.finest_scale}); got {len(self.backbone)}, "
                f"{len(self.encoder)}, {len(self.decoder)}"
            )
        if not 0 <= self.local_cost_radius <= self.max_displacement:
            raise ValueError(
                f"local_cost_radius must lie in [0, max_displacement = {self.max_displacement}], "
                f"got {self.local_cost_radius}"
            )
        if not set(self.local_cost_scales) <= set(LOCAL_COST_SCALES) or len(
            set(self.local_cost_scales)
        ) != len(self.local_cost_scales):
            raise ValueError(
                f"local_cost_scales must hold distinct values from {LOCAL_COST_SCALES} (1/8, 1/4, "
                f"1/2), got {self.local_cost_scales}"
            )
        if (
            self.local_cost_radius
            and min(self.local_cost_scales, default=self.finest_scale) < self.finest_scale
        ):
            raise ValueError(
                f"local_cost_scales {self.local_cost_scales} reach below the pyramid's finest "
                f"scale, 1/{self.finest_scale}"
            )
        if len(self.camera_refinement) not in (0, 4) or any(w < 1 for w in self.camera_refinement):
            raise ValueError(
                "camera_refinement must be () or 4 positive widths (f_2, f_4, r_4 block, r_2 "
                f"block), got {self.camera_refinement}"
            )
        if len(self.camera_refinement_radii) != 2 or any(
            r < 0 for r in self.camera_refinement_radii
        ):
            raise ValueError(
                "camera_refinement_radii must be 2 radii >= 0 (at 1/4 and 1/2), got "
                f"{self.camera_refinement_radii}"
            )
        steps = self.camera_refinement_steps
        if len(steps) != 2 or steps[0] < 1 or steps[1] < 0:
            raise ValueError(
                "camera_refinement_steps must be 2 step counts (at 1/4, at least 1, and at 1/2, "
                f"0 or more), got {steps}"
            )
        reads_half = [
            name for name in ("confidence_head", "convex_upsampling") if getattr(self, name)
        ]
        if steps[1] == 0 and reads_half:
            raise ValueError(
                f"{' and '.join(reads_half)} read the 1/2 step's d_2, and camera_refinement_steps "
                f"{steps} has no 1/2 step: set {' and '.join(reads_half)} to 0"
            )
        if self.camera_refinement_search < 0 or (
            self.camera_refinement_search and not self.camera_refinement
        ):
            raise ValueError(
                "camera_refinement_search must be 0 or a range > 0 of 1/4-grid cells, and it "
                f"feeds the camera refinement (camera_refinement = {self.camera_refinement}); "
                f"got {self.camera_refinement_search}"
            )
        if self.camera_refinement_half_depth < 1:
            raise ValueError(
                "camera_refinement_half_depth must be >= 1 (the stride-2 convolution of f_2, then "
                f"residual blocks), got {self.camera_refinement_half_depth}"
            )
        if self.confidence_head < 0 or (self.confidence_head and not self.camera_refinement):
            raise ValueError(
                "confidence_head must be 0 or a width > 0, and it reads the camera refinement's "
                f"cues (camera_refinement = {self.camera_refinement}); got {self.confidence_head}"
            )
        if not 0.0 <= self.leaky_relu_slope < 1.0:
            raise ValueError(f"leaky_relu_slope must lie in [0, 1), got {self.leaky_relu_slope}")
        if self.convex_upsampling < 0 or (
            self.convex_upsampling and not self.camera_refinement and self.finest_scale != 2
        ):
            raise ValueError(
                "convex_upsampling must be 0 or a width > 0, and it upsamples a d_2: the camera "
                f"refinement's (camera_refinement = {self.camera_refinement}) or the pyramid's "
                f"(finest_scale 2, got {self.finest_scale}); got {self.convex_upsampling}"
            )
        self._check_stem()
        if self.step_median < 0:
            raise ValueError(f"step_median must be 0 or a radius > 0 px, got {self.step_median}")
        if not 0.1 <= self.inference_scale <= 1.0:
            raise ValueError(f"inference_scale must lie in [0.1, 1.0], got {self.inference_scale}")

    def _check_stem(self) -> None:
        if self.backbone_stem not in ("vgg", "strided"):
            raise ValueError(
                f"backbone_stem must be 'vgg' or 'strided', got {self.backbone_stem!r}"
            )
        if self.backbone_stem == "strided" and self.finest_scale == 1:
            raise ValueError(
                "the strided backbone_stem has no full-size features: finest_scale must be 2 or "
                "4, got 1"
            )
        if self.edge_stages not in (3, 5):
            raise ValueError(f"edge_stages must be 3 or 5, got {self.edge_stages}")
        if self.decoder_depth < 1:
            raise ValueError(f"decoder_depth must be >= 1, got {self.decoder_depth}")

    @property
    def refined_scales(self) -> int:
        """Residual-pyramid scales from 1/coarsest_scale to 1/finest_scale: from 1/64, 7 (full
        size), 6 (1/2) or 5 (1/4); one fewer from 1/32."""
        return self.coarsest_scale.bit_length() - self.finest_scale.bit_length() + 1

    def refines_camera_grid_at(self, scale: float) -> bool:
        """Whether the camera refinement has work at ``inference_scale`` ``scale``: while the
        network's finest estimate, 1/``finest_scale`` of its input, is coarser than 1/2 of the
        camera (a network to 1/2 below scale 1.0, one to 1/4 at every scale)."""
        return bool(self.camera_refinement) and scale < self.finest_scale / 2

    def replace(self, **changes) -> "EdgeStereoConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "EdgeStereoConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown EdgeStereoConfig fields {unknown}; known: {sorted(known)}")
        tuples = {k: tuple(v) for k, v in values.items() if isinstance(v, list)}
        return cls(**{**values, **tuples})


PRESETS: dict[str, EdgeStereoConfig] = {
    # VGG-16 widths as in the paper; F_m with 128 channels (Sec. 4.1), DispNetC-like encoder.
    "paper": EdgeStereoConfig(
        preset="paper",
        backbone=(64, 128, 256, 512, 512),
        reduced_width=32,
        mixed_width=128,
        edge_side_width=16,
        context_width=32,
        encoder=(256, 512, 512, 512, 1024),
        decoder=(256, 256, 128, 64, 32, 32, 16),
        cost_prior=False,
        inference_scale=1.0,
    ),
    # Same topology, CPU widths (<= 6 GFLOP for a 640x480 pair at the default inference size),
    # run at half size; the pyramid stops at 1/4, with local matching costs at 1/8 and 1/4 and a
    # camera refinement on the camera's own pixels (deviations: model/edgestereo.py, and
    # docs/MODEL.md for what each one measured).
    "lite": EdgeStereoConfig(
        decoder=(64, 48, 32, 24, 32),
        finest_scale=4,
        leaky_relu_slope=0.1,
        inference_scale=0.5,
        local_cost_radius=4,
        local_cost_scales=(8, 4),
        camera_refinement=(8, 16, 24, 8),
    ),
    # The lite network's structure on the camera's own pixels (inference_scale 1.0), so it
    # matches on 1/4 of the camera in S's time: a strided stem, HED_beta on the shared stages,
    # one-layer estimation blocks from 1/32 to 1/2 without the warps or the cost prior, and convex
    # upsampling to the camera (deviations: model/backbone.py, model/edge_branch.py,
    # model/residual_pyramid.py; docs/MODEL.md).
    "quarter": EdgeStereoConfig(
        preset="quarter",
        backbone=(8, 16, 24, 32, 32),
        backbone_stem="strided",
        edge_stages=3,
        encoder=(32, 48, 64, 96),
        coarsest_scale=32,
        decoder=(64, 48, 32, 24, 12),
        decoder_depth=1,
        geometry=False,
        cost_prior=False,
        finest_scale=2,
        leaky_relu_slope=0.1,
        local_cost_radius=2,
        local_cost_scales=(8, 4),
        convex_upsampling=8,
        inference_scale=1.0,
    ),
}


def preset_config(name: str, **overrides) -> EdgeStereoConfig:
    """The named preset, with keyword overrides (``edge``, ``context_pyramid``...)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[name].replace(**overrides)
