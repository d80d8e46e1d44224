# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The network as the predictor runs it, for the losses of training and adaptation alike."""

from __future__ import annotations

import torch

from ..model.predictor import resize_image, scaled_size

__all__ = ["forward_at_scale"]


def forward_at_scale(
    model: torch.nn.Module,
    left: torch.Tensor,
    right: torch.Tensor,
    scale: float,
    confidence: bool = False,
):
    """The network on the pair shrunk by ``scale`` (as ``StereoPredictor`` runs it), its camera
    refinement (and with ``confidence`` its confidence head), where it has work at that scale, on
    the pair itself."""
    h, w = left.shape[-2:]
    size = scaled_size(h, w, scale)
    network = (
        (left, right) if size == (h, w) else (resize_image(left, size), resize_image(right, size))
    )
    camera = (
        (left, right)
        if getattr(model, "module", model).config.refines_camera_grid_at(scale)
        else ()
    )
    return model(*network, *camera, confidence=confidence)
