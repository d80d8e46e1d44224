# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo train``: the three-phase training of Sec. 3.5 / 4.4.

Phase 1 trains HED_beta with the class-balanced cross-entropy; phase 2 the disparity branch
with the edge-only layers frozen, deep supervision of L1 + lambda_ds * edge-aware smoothness;
phase 3 all layers with L1 deep supervision. The paper keeps an ImageNet VGG-16 backbone
frozen throughout; none exists here, so the backbone is trained unless ``--freeze-backbone``
(use with ``--backbone-weights``, a torchvision VGG-16 state dict).

Phase 4 (a deviation, see model/camera_refinement.py) trains the camera refinement and its convex
upsampling with every other layer frozen, on camera-size crops: the network runs on them shrunk
by the preset's ``inference_scale``, as the predictor runs it (or by each of ``--camera-scales``
in turn), and the refinement's two estimates are supervised with L1 at the camera's size.
``--refinement-steps`` first grows the refinement by further residual steps, and
``--refinement-search`` gives its 1/4 steps the best match of a full-range correlation.

Phase 5 (a deviation as well) trains every layer together on such crops: the network's
per-scale estimates (upsampled to the crop), its cost prior and the refinement's two estimates
are all supervised at the camera's size, so the network learns what the refinement needs; the
edge loss is kept beside them as in phase 3.

Phase 6 (not in the paper) trains the confidence head alone on the frozen network, on the same
crops: binary cross-entropy against whether each pixel's disparity is within 1 px of the truth
(model/confidence.py). A network without a head gets one of ``CONFIDENCE_WIDTH`` channels.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from ..data.synthetic import HELD_OUT_SEED, RANGE_PRIORS
from ..model import (
    EdgeStereo,
    EdgeStereoConfig,
    StereoOutput,
    build_model,
    load_weights,
    save_weights,
)
from ..model.backbone import TORCHVISION_VGG16_LAYERS
from ..model.confidence import CUE_CHANNELS
from ..model.layers import resize_disparity
from ..model.losses import (
    confidence_loss,
    deep_supervision,
    depth_step_weights,
    edge_supervision,
    masked_l1,
    valid_mask,
)
from ..model.padding import InputPadder
from ..model.predictor import scaled_size
from .checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from .data import RANGE_SCOPES, synthetic_pairs, training_pairs
from .distributed import DistributedContext, init_distributed
from .forward import forward_at_scale
from .real_pairs import REAL_TRAINS, RealPairSteps
from .schedules import RECIPES, learning_rate

__all__ = [
    "add_arguments",
    "run",
    "TrainOptions",
    "train_options",
    "train_phase",
    "phase_loss",
    "network_loss",
    "refinement_loss",
    "load_vgg16_backbone",
    "warm_start",
    "COST_PRIOR_WEIGHT",
    "with_confidence_head",
    "with_convex_upsampling",
    "with_refinement_steps",
    "with_refinement_search",
    "with_refinement_radii",
    "with_refinement_half_depth",
    "with_refinement_half_width",
]

# phases on camera-size crops, the network on them shrunk by inference_scale
CAMERA_PHASES = (4, 5, 6, 7)
CONFIDENCE_WIDTH = 16  # phase 6: the hidden width of a new confidence head
CONVEX_WIDTH = 8  # phase 7: the hidden width of a new convex upsampling
# L1 weight of the soft-argmin cost prior (deviation, see model/edgestereo.py)
COST_PRIOR_WEIGHT = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--phase",
        type=int,
        choices=(1, 2, 3, 4, 5, 6, 7),
        required=True,
        help="1-3: Sec. 3.5; 4: the camera refinement and its upsampling; 5: every layer, the "
        "refinement in the loop; 6: the confidence head alone; 7: the convex upsampling alone",
    )
    parser.add_argument("--preset", default="lite", choices=sorted(RECIPES))
    parser.add_argument(
        "--no-edge", action="store_true", help="train CP-RPN (no edge branch; phases 2-3 only)"
    )
    parser.add_argument("--context-pyramid", default="P-2_4_8_16")
    parser.add_argument(
        "--init", type=Path, help="weights (.safetensors) or checkpoint (.pt) of the previous phase"
    )
    parser.add_argument(
        "--warm-start",
        type=Path,
        metavar="FILE",
        help="weights (.safetensors) or checkpoint (.pt) of another configuration: tensors whose "
        "name and shape match are copied into a new --preset network, the rest keep their "
        "initialisation",
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="output folder: checkpoints, CSV log, weights"
    )
    parser.add_argument("--resume", action="store_true", help="continue from OUT/phase<N>_last.pt")
    parser.add_argument("--iterations", type=int, help="override the recipe's iteration count")
    parser.add_argument("--batch-size", type=int)
    parser.add_argument("--lr", type=float)
    parser.add_argument(
        "--crop", type=int, nargs=2, default=(256, 384), metavar=("H", "W"), help="multiples of 64"
    )
    parser.add_argument(
        "--dataset",
        default="synthetic",
        help="synthetic, synthetic-v2 (data/splits.py), synthetic-mix (the two in turn), or "
        "KIND:ROOT for a real dataset (see edgestereo_ros.data.loaders)",
    )
    parser.add_argument(
        "--photos",
        type=Path,
        help="synthetic-v2: a directory of photographs used beside the bundled ones "
        "(fill one with `edgestereo photos DIR`)",
    )
    parser.add_argument(
        "--max-disparity",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="synthetic scenes: draw each scene's largest disparity from LO..HI px (default: "
        "each generator's own, 10-80 and 8 to 0.3 of the width)",
    )
    parser.add_argument(
        "--range-prior",
        choices=RANGE_PRIORS,
        default="uniform",
        help="synthetic scenes: how the largest disparity is drawn from its range; log-uniform "
        "gives every octave as many scenes, so a wide range keeps ordinary scenes common",
    )
    parser.add_argument(
        "--range-scope",
        choices=RANGE_SCOPES,
        default="all",
        help="synthetic-mix: the scenes --max-disparity and --range-prior set: all, or data v2 "
        "alone (the original scenes keep their own 10-80)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--threads", type=int, help="torch intra-op threads")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda")
    parser.add_argument("--freeze-backbone", action="store_true")
    parser.add_argument(
        "--backbone-weights", type=Path, help="torchvision VGG-16 state dict for conv1-conv5"
    )
    parser.add_argument("--checkpoint-every", type=int, default=250)
    parser.add_argument(
        "--minutes",
        type=float,
        help="stop after this many minutes of this run, with a checkpoint to --resume from and "
        "the weights so far in OUT/phase<N>_partial.safetensors (a chunk of a long phase)",
    )
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--grad-clip", type=float, default=1.0)
    parser.add_argument(
        "--refinement-steps",
        type=int,
        nargs=2,
        metavar=("QUARTER", "HALF"),
        help="phase 4: grow the camera refinement to this many residual steps at 1/4 and 1/2 of "
        "the camera (the new blocks start at zero, so training starts from the network as it was)",
    )
    parser.add_argument(
        "--refinement-search",
        type=int,
        metavar="CELLS",
        help="phase 4: the camera refinement's 1/4 steps also see the best match of a "
        "full-range correlation over this many 1/4-grid cells (the new inputs start at zero)",
    )
    parser.add_argument(
        "--refinement-radii",
        type=int,
        nargs=2,
        metavar=("QUARTER", "HALF"),
        help="phase 4: widen the camera refinement's local costs to these radii at 1/4 and 1/2 "
        "of the camera (the new shifts start at zero, so training starts from the network as it "
        "was)",
    )
    parser.add_argument(
        "--refinement-half-depth",
        type=int,
        metavar="N",
        help="phase 4: grow f_2, the camera refinement's features at 1/2, to its stride-2 "
        "convolution and N - 1 residual blocks (each starts at zero)",
    )
    parser.add_argument(
        "--refinement-half-width",
        type=int,
        metavar="N",
        help="widen the camera refinement's residual blocks at 1/2 of the camera to N hidden "
        "channels (the new ones start with zero outgoing weights)",
    )
    parser.add_argument(
        "--confidence-width",
        type=int,
        metavar="N",
        help=f"phase 6: train a new confidence head N wide in place of the network's own (if "
        f"it has one of another width); default: the network's head, or a new one "
        f"{CONFIDENCE_WIDTH} wide",
    )
    parser.add_argument(
        "--camera-scales",
        type=float,
        nargs="+",
        metavar="SCALE",
        help="phases 4-7: the network's input scales on the camera-size crops, one per iteration "
        "in turn (default: the preset's inference_scale); 0.5 1.0 trains the camera refinement "
        "for both the default scale and the camera's full resolution",
    )
    parser.add_argument(
        "--step-weight",
        type=float,
        default=1.0,
        metavar="W",
        help="phases 4 and 5: the camera refinement's L1 weighs the pixels within 3 px of a true "
        "depth step (a jump above 2 px) W times the others (default 1: the paper's plain mean)",
    )
    parser.add_argument(
        "--real-pair",
        dest="real_pairs",
        nargs=2,
        action="append",
        type=Path,
        default=[],
        metavar=("LEFT", "RIGHT"),
        help="phase 5: an unlabeled rectified pair of a real camera; repeatable. After every "
        "--real-every synthetic steps, one step of edgestereo adapt's self-supervised loss on "
        "one of them (training/real_pairs.py)",
    )
    parser.add_argument(
        "--real-every",
        type=int,
        default=1,
        metavar="N",
        help="phase 5 with --real-pair: a real-pair step after every N synthetic steps",
    )
    parser.add_argument(
        "--real-num-disparities",
        type=int,
        metavar="N",
        help="phase 5 with --real-pair: StereoSGBM's range for their proxy labels, a multiple "
        "of 16; default: one covering the starting network's output",
    )
    parser.add_argument(
        "--real-trains",
        choices=REAL_TRAINS,
        default="all",
        help="phase 5 with --real-pair: the layers a real-pair step trains: all of phase 5's, "
        "or the camera refinement and its convex upsampling alone (default: all)",
    )
    parser.add_argument(
        "--edge-loss-weight",
        type=float,
        help="phase 3: weight of the edge loss beside L1 (recipe default; the paper uses none)",
    )


def load_vgg16_backbone(model: EdgeStereo, path: Path) -> None:
    """Copy torchvision ``vgg16().state_dict()`` conv weights into the backbone and HED_beta."""
    if model.backbone.strided or (
        model.edge_branch is not None and model.edge_branch.conv4 is None
    ):
        raise ValueError(
            f"{path}: VGG-16 weights fit only VGG's stages (backbone_stem 'vgg', edge_stages 5); "
            f"this network has backbone_stem {model.config.backbone_stem!r} and edge_stages "
            f"{model.config.edge_stages}"
        )
    state = torch.load(path, map_location="cpu", weights_only=True)
    targets = {
        "conv1": model.backbone.conv1,
        "conv2": model.backbone.conv2,
        "conv3": model.backbone.conv3,
    }
    if model.edge_branch is not None:
        targets.update(conv4=model.edge_branch.conv4, conv5=model.edge_branch.conv5)
    for stage, indices in TORCHVISION_VGG16_LAYERS.items():
        if stage not in targets:
            continue
        for layer, index in zip(targets[stage], indices):
            conv = layer[0]
            weight, bias = (
                state.get(f"features.{index}.weight"),
                state.get(f"features.{index}.bias"),
            )
            if weight is None or weight.shape != conv.weight.shape:
                raise ValueError(
                    f"{path}: features.{index}.weight is "
                    f"{None if weight is None else tuple(weight.shape)}, the network's {stage} "
                    f"needs {tuple(conv.weight.shape)} (use --preset paper for VGG-16 widths)"
                )
            with torch.no_grad():
                conv.weight.copy_(weight)
                conv.bias.copy_(bias)


def set_trainable(model: EdgeStereo, phase: int, freeze_backbone: bool) -> list[torch.nn.Parameter]:
    """Phase 1: backbone + edge branch; phase 2: all but the edge-only layers; phase 3: all but
    the camera refinement; phase 4: the camera refinement and its convex upsampling; phase 5: all
    but the confidence head; phase 6: the confidence head alone (it is never trained in the
    others); phase 7: the convex upsampling alone (phases 1-3 leave it as it is, unless it
    follows the pyramid: then phases 2 and 3 train it, with the layers before it)."""
    if phase in CAMERA_PHASES and model.camera_refinement is None:
        raise ValueError(
            f"--phase {phase} trains the camera refinement, and this network has none "
            "(camera_refinement = ()): start from a network that has one (--warm-start FILE "
            "--preset lite)"
        )
    if phase in CAMERA_PHASES and not model.config.refines_camera_grid_at(
        model.config.inference_scale
    ):
        raise ValueError(
            f"--phase {phase} trains the camera refinement, which has no work at this network's "
            f"inference_scale {model.config.inference_scale}: its 1/{model.config.finest_scale} "
            "estimate already lies on 1/2 of the camera"
        )
    # the convex upsampling follows the camera refinement, or else the pyramid
    upsampling_phases = (4, 5, 7) if model.camera_refinement is not None else (2, 3)
    for name, param in model.named_parameters():
        in_backbone = name.startswith("backbone.")
        in_edge = name.startswith("edge_branch.")
        in_refinement = name.startswith("camera_refinement.")
        in_confidence = name.startswith("confidence_head.")
        in_upsampling = name.startswith("convex_upsampling.")
        if in_confidence or phase == 6:
            param.requires_grad = in_confidence and phase == 6
            continue
        if in_upsampling or phase == 7:
            param.requires_grad = in_upsampling and phase in upsampling_phases
            continue
        if phase == 4:
            param.requires_grad = in_refinement
            continue
        if in_refinement:
            param.requires_grad = phase == 5
        elif phase == 1:
            param.requires_grad = in_backbone or in_edge
        elif phase == 2:
            param.requires_grad = not in_edge
        else:
            param.requires_grad = True
        if freeze_backbone and in_backbone:
            param.requires_grad = False
    return [p for p in model.parameters() if p.requires_grad]


def _grown(model: EdgeStereo, field: str, width: int) -> EdgeStereo:
    """``model`` itself if its ``field`` module exists, else a copy of it with a new one."""
    if getattr(model.config, field):
        return model
    grown = EdgeStereo(model.config.replace(**{field: width}))
    grown.load_state_dict(model.state_dict(), strict=False)
    return grown


def with_confidence_head(model: EdgeStereo, width: int | None = None) -> EdgeStereo:
    """``model`` itself if it has a confidence head (``width`` None) or one ``width`` wide, else
    a copy of it with a new head (``CONFIDENCE_WIDTH`` wide for None), any old one dropped."""
    if width is None or model.config.confidence_head == width:
        return _grown(model, "confidence_head", CONFIDENCE_WIDTH)
    if width < 1:
        raise ValueError(f"--confidence-width must be >= 1, got {width}")
    fresh = EdgeStereo(model.config.replace(confidence_head=width))
    kept = {k: v for k, v in model.state_dict().items() if not k.startswith("confidence_head.")}
    fresh.load_state_dict(kept, strict=False)
    return fresh


def with_convex_upsampling(model: EdgeStereo, width: int = CONVEX_WIDTH) -> EdgeStereo:
    """``model`` itself if it has a convex upsampling, else a copy of it with a new one (which
    begins as bilinear upsampling)."""
    return _grown(model, "convex_upsampling", width)


def _regrown(
    model: EdgeStereo, grows: bool, request: str, state: str, **field: object
) -> EdgeStereo | None:
    """None if ``model`` already has the one config ``field`` asks for, else a fresh network
    with it, for the caller to fill from ``model``. A growth flag's error where the network has
    no camera refinement or the request would shrink it: ``request`` is the flag as given,
    ``state`` what the network has."""
    ((name, value),) = field.items()
    if getattr(model.config, name) == value:
        return None
    if model.camera_refinement is None or not grows:
        raise ValueError(
            f"{request}: this network's {state} (camera_refinement = "
            f"{model.config.camera_refinement})"
        )
    return EdgeStereo(model.config.replace(**field))


def with_refinement_steps(model: EdgeStereo, steps: tuple[int, int]) -> EdgeStereo:
    """``model`` itself if its camera refinement takes ``steps``, else a copy grown to them (the
    new blocks start at zero: the copy predicts what ``model`` does)."""
    have = model.config.camera_refinement_steps
    grown = _regrown(
        model,
        camera_refinement_steps=tuple(steps),
        grows=all(n >= h for n, h in zip(steps, have)),
        request=f"--refinement-steps {steps[0]} {steps[1]}",
        state=f"camera refinement takes {have[0]} {have[1]} steps and can only grow",
    )
    if grown is not None:
        grown.load_state_dict(model.state_dict(), strict=False)
    return model if grown is None else grown


def with_refinement_search(model: EdgeStereo, search: int) -> EdgeStereo:
    """``model`` itself if its 1/4 refinement steps search ``search`` cells, else a copy that
    does; the best match's new input channels start at zero, so the copy predicts what
    ``model`` does."""
    if model.camera_refinement is None or search < 1:
        raise ValueError(
            f"--refinement-search {search}: expected a range >= 1 for a network with a camera "
            f"refinement (camera_refinement = {model.config.camera_refinement})"
        )
    if model.config.camera_refinement_search == search:
        return model
    grown = EdgeStereo(model.config.replace(camera_refinement_search=search))
    own = grown.state_dict()
    for name, value in model.state_dict().items():
        target = own[name]
        if value.shape == target.shape:
            target.copy_(value)
        else:  # a 1/4 block's first convolution gains input channels: the old ones lead
            target.zero_()[:, : value.shape[1]].copy_(value)
    return grown


def with_refinement_half_depth(model: EdgeStereo, depth: int) -> EdgeStereo:
    """``model`` itself if f_2 has ``depth`` stages, else a copy grown to them (the new residual
    blocks start at zero: the copy predicts what ``model`` does)."""
    have = model.config.camera_refinement_half_depth
    grown = _regrown(
        model,
        camera_refinement_half_depth=depth,
        grows=depth >= have,
        request=f"--refinement-half-depth {depth}",
        state=f"f_2 has {have} stages and can only grow",
    )
    if grown is not None:
        missing, unexpected = grown.load_state_dict(model.state_dict(), strict=False)
        assert not unexpected and all(".features_half_blocks." in name for name in missing)
    return model if grown is None else grown


def with_refinement_half_width(model: EdgeStereo, width: int) -> EdgeStereo:
    """``model`` itself if its 1/2 blocks (r_2) are ``width`` wide, else a copy with wider ones:
    each new hidden channel starts at He init and its outgoing weights at zero, so the copy
    predicts what ``model`` does."""
    *leading, have = model.config.camera_refinement or (0, 0, 0, 0)
    grown = _regrown(
        model,
        camera_refinement=(*leading, width),
        grows=width >= have,
        request=f"--refinement-half-width {width}",
        state=f"1/2 blocks are {have} wide and can only widen",
    )
    if grown is None:
        return model
    own = grown.state_dict()
    for name, value in model.state_dict().items():  # the old channels lead every tensor
        own[name][tuple(slice(0, n) for n in value.shape)] = value
    return grown


def _cost_layout(name: str, config: EdgeStereoConfig) -> list[tuple[str, int]]:
    """The leading input channels of the first convolution ``name``: ("keep", count) channels
    that keep their meaning and ("cost", scale) the local cost at 1/4 (0) or 1/2 (1) of the
    camera; the channels after them keep theirs."""
    half, quarter = config.camera_refinement[:2]
    if name.startswith(("camera_refinement.block_quarter.", "camera_refinement.steps_quarter.")):
        return [("keep", quarter), ("cost", 0)]
    if name.startswith(("camera_refinement.block_half.", "camera_refinement.steps_half.")):
        return [("keep", half), ("cost", 1)]
    return [("keep", CUE_CHANNELS), ("cost", 0), ("cost", 1)]  # the confidence head


def _new_channels(
    layout: list[tuple[str, int]], have: tuple[int, int], radii: tuple[int, int], channels: int
) -> list[int]:
    """Where each of the ``channels`` old input channels lands once the costs widen from radii
    ``have`` to ``radii``: every old shift keeps its place relative to its cost's centre."""
    index: list[int] = []
    new = 0
    for kind, value in layout:
        if kind == "keep":
            index += range(new, new + value)
            new += value
        else:
            r_old, r_new = have[value], radii[value]
            index += range(new + r_new - r_old, new + r_new + r_old + 1)
            new += 2 * r_new + 1
    return index + list(range(new, new + channels - len(index)))


def with_refinement_radii(model: EdgeStereo, radii: tuple[int, int]) -> EdgeStereo:
    """``model`` itself if its camera refinement's local costs have ``radii``, else a copy whose
    costs reach further: every convolution that reads a cost (the scale's residual blocks, the
    confidence head) gains the new outer shifts at zero around the old ones, so the copy
    predicts what ``model`` does."""
    have = model.config.camera_refinement_radii
    grown = _regrown(
        model,
        camera_refinement_radii=tuple(radii),
        grows=all(r >= h for r, h in zip(radii, have)),
        request=f"--refinement-radii {radii[0]} {radii[1]}",
        state=f"camera refinement reads costs of radii {have[0]} {have[1]} and can only widen them",
    )
    if grown is None:
        return model
    own = grown.state_dict()
    for name, value in model.state_dict().items():
        target = own[name]
        if value.shape == target.shape:
            target.copy_(value)
        else:
            index = _new_channels(
                _cost_layout(name, model.config), have, tuple(radii), value.shape[1]
            )
            target.zero_()[:, index] = value
    return grown


def refinement_loss(
    out: StereoOutput, net: EdgeStereo, gt: torch.Tensor, step_weight: float = 1.0
) -> torch.Tensor:
    """Phases 4 and 5: L1 of each camera-refinement estimate at the ground truth's size,
    upsampled bilinearly, the last one by the network's convex upsampling where it has one (its
    output, ``out.disparity``), so that module is in the loop; pixels beside true depth steps
    weigh ``step_weight`` (``depth_step_weights``)."""
    mask = valid_mask(gt)
    weight = depth_step_weights(gt, step_weight) if step_weight != 1.0 else None
    convex = net.convex_upsampling is not None
    bilinear = out.refinements[:-1] if convex else out.refinements
    estimates = [resize_disparity(d, tuple(gt.shape[-2:])) for d in bilinear]
    finals = estimates + ([out.disparity] if convex else [])
    return sum(masked_l1(d, gt, mask, weight) for d in finals)


def phase_loss(
    model: torch.nn.Module,
    net: EdgeStereo,
    batch: dict,
    phase: int,
    smoothness_weight: float,
    edge_weight: float = 0.0,
    scale: float | None = None,
    step_weight: float = 1.0,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Loss of one batch and the full-size disparity prediction (None in phase 1).

    ``edge_weight`` (phases 3 and 5) keeps the class-balanced edge loss beside L1, a deviation
    from Sec. 3.5 that keeps the published edge map sharp while the shared layers move. Phases
    4-7 run the network at ``scale`` (default: its ``inference_scale``); in phases 4 and 5 the
    camera refinement's L1 weighs the pixels beside true depth steps ``step_weight``."""
    scale = net.config.inference_scale if scale is None else scale
    if phase == 1:
        label = batch["edge"]
        edges = net.detect_edges(batch["left"])
        return edge_supervision(edges.side_logits + [edges.fused_logits], label), None
    if phase == 4:
        out = forward_at_scale(model, batch["left"], batch["right"], scale)
        return refinement_loss(out, net, batch["disparity"], step_weight), out.disparity
    if phase == 6:
        out = forward_at_scale(model, batch["left"], batch["right"], scale, confidence=True)
        loss = confidence_loss(out.confidence_logits, out.disparity, batch["disparity"])
        return loss, out.disparity
    if phase == 7:
        out = forward_at_scale(model, batch["left"], batch["right"], scale)
        gt = batch["disparity"]
        return masked_l1(out.disparity, gt, valid_mask(gt)), out.disparity
    if phase == 5:
        out = forward_at_scale(model, batch["left"], batch["right"], scale)
        loss = network_loss(out, batch, smoothness_weight=0.0, edge_weight=edge_weight)
        refined = refinement_loss(out, net, batch["disparity"], step_weight)
        return loss + refined, out.disparity
    out = model(batch["left"], batch["right"])
    return network_loss(
        out,
        batch,
        smoothness_weight if phase == 2 else 0.0,
        edge_weight if phase == 3 else 0.0,
        detach_edge=phase == 2,
    ), out.disparity


def network_loss(
    out, batch: dict, smoothness_weight: float, edge_weight: float, detach_edge: bool = False
) -> torch.Tensor:
    """Deep supervision of the network's per-scale estimates (each upsampled to the ground
    truth's size), the cost prior's L1 and, with ``edge_weight``, the edge loss on the label
    max-pooled to the edge maps' size (so thin edges survive a shrunk network input)."""
    gt = batch["disparity"]
    edge = out.edge.detach() if (detach_edge and out.edge is not None) else None
    padded = InputPadder(*gt.shape[-2:], out.padding_multiple or 64).padded_size
    loss = deep_supervision(out.disparities, gt, edge, smoothness_weight, padded)
    if out.cost_prior is not None:
        prior = resize_disparity(out.cost_prior, padded)[..., : gt.shape[-2], : gt.shape[-1]]
        loss = loss + COST_PRIOR_WEIGHT * masked_l1(prior, gt)
    if edge_weight > 0 and out.edge_logits is not None and "edge" in batch:
        loss = loss + edge_weight * edge_supervision(out.edge_logits, batch["edge"])
    return loss


LOG_COLUMNS = ["step", "phase", "loss", "train_epe", "lr", "sec_per_it", "eval_epe", "real_loss"]


def _log_rows_until(path: Path, step: int) -> list[list[str]]:
    """Rows of an existing CSV log up to ``step``: a resumed run rewrites what came after."""
    if step == 0 or not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.reader(f))[1:]
    return [row for row in rows if row and int(row[0]) <= step]


def _batch_epe(pred: torch.Tensor, gt: torch.Tensor) -> float:
    mask = valid_mask(gt)
    return float((pred - gt).abs()[mask].mean()) if mask.any() else float("nan")


@torch.no_grad()
def evaluate_synthetic(
    net: EdgeStereo, crop: tuple[int, int], count: int = 8, scale: float = 1.0
) -> float:
    """Mean EPE on ``count`` held-out synthetic scenes (seed HELD_OUT_SEED), the
    network at ``scale``."""
    was_training = net.training
    net.eval()
    data = synthetic_pairs(HELD_OUT_SEED, crop)
    errors = []
    for i in range(count):
        sample = data[i]
        out = forward_at_scale(net, sample["left"][None], sample["right"][None], scale)
        errors.append(_batch_epe(out.disparity, sample["disparity"][None]))
    net.train(was_training)
    return float(np.mean(errors))


def warm_start(model: EdgeStereo, path: Path) -> list[str]:
    """Copy every tensor of ``path`` whose name and shape match into ``model``; returns the names
    of the model's tensors left at their initialisation.

    A convolution that gained input channels (a new cue appended to its input) keeps the source
    weights for its first channels and zero for the new ones, so the warm-started network
    computes what the source did until training gives the new cue weight."""
    if path.suffix == ".pt":
        source = load_checkpoint(path)["model"]
    else:
        source = load_weights(path)[0].state_dict()
    target = model.state_dict()
    kept = {}
    for name, tensor in source.items():
        if name not in target:
            continue
        want = target[name]
        if want.shape == tensor.shape:
            kept[name] = tensor
        elif (
            want.dim() == 4
            and want.shape[0] == tensor.shape[0]
            and want.shape[2:] == tensor.shape[2:]
            and want.shape[1] > tensor.shape[1]
        ):
            widened = torch.zeros_like(want)
            widened[:, : tensor.shape[1]] = tensor
            kept[name] = widened
    if not kept:
        raise ValueError(
            f"--warm-start {path}: no tensor matches the {model.config.preset} network in name "
            "and shape"
        )
    model.load_state_dict(kept, strict=False)
    return sorted(set(target) - set(kept))


def _initial_model(args: TrainOptions, ctx: DistributedContext) -> EdgeStereo:
    if args.init is not None and args.warm_start is not None:
        raise ValueError(
            "--init and --warm-start exclude each other: --init continues one network, "
            "--warm-start seeds a new one"
        )
    if args.warm_start is not None:
        model = build_model(
            args.preset, edge=not args.no_edge, context_pyramid=args.context_pyramid
        )
        fresh = warm_start(model, args.warm_start)
        if ctx.is_main:
            print(
                f"warm start from {args.warm_start}: {len(fresh)} tensors keep their "
                f"initialisation: {', '.join(fresh) or 'none'}"
            )
    elif args.init is None:
        model = build_model(
            args.preset, edge=not args.no_edge, context_pyramid=args.context_pyramid
        )
    elif args.init.suffix == ".pt":
        state = load_checkpoint(args.init)
        model = EdgeStereo(state["config"])
        model.load_state_dict(state["model"])
    else:
        model, _ = load_weights(args.init)
    if args.backbone_weights is not None:
        load_vgg16_backbone(model, args.backbone_weights)
    if args.phase == 6:
        model = with_confidence_head(model, args.confidence_width)
    if args.phase == 7:
        model = with_convex_upsampling(model)
    if args.refinement_steps is not None:
        model = with_refinement_steps(model, args.refinement_steps)
    if args.refinement_search is not None:
        model = with_refinement_search(model, args.refinement_search)
    if args.refinement_radii is not None:
        model = with_refinement_radii(model, tuple(args.refinement_radii))
    if args.refinement_half_depth is not None:
        model = with_refinement_half_depth(model, args.refinement_half_depth)
    if args.refinement_half_width is not None:
        model = with_refinement_half_width(model, args.refinement_half_width)
    return model.to(ctx.device)


@dataclass(frozen=True)
class TrainOptions:
    """One phase's run: the ``edgestereo train`` flags of the same names."""

    phase: int
    out: Path
    preset: str = "lite"
    no_edge: bool = False
    context_pyramid: str = "P-2_4_8_16"
    init: Path | None = None
    warm_start: Path | None = None
    resume: bool = False
    iterations: int | None = None  # None: the recipe's (schedules.py), and so below
    batch_size: int | None = None
    lr: float | None = None
    crop: tuple[int, int] = (256, 384)
    dataset: str = "synthetic"
    photos: Path | None = None
    max_disparity: tuple[float, float] | None = None
    range_prior: str = "uniform"
    range_scope: str = "all"
    seed: int = 0
    workers: int = 1
    threads: int | None = None
    device: str = "auto"
    freeze_backbone: bool = False
    backbone_weights: Path | None = None
    checkpoint_every: int = 250
    minutes: float | None = None  # None: run the phase to its end
    eval_every: int = 500
    grad_clip: float = 1.0
    edge_loss_weight: float | None = None
    refinement_steps: tuple[int, int] | None = None
    refinement_search: int | None = None
    refinement_radii: tuple[int, int] | None = None
    refinement_half_depth: int | None = None
    refinement_half_width: int | None = None
    confidence_width: int | None = None
    camera_scales: tuple[float, ...] | None = None
    step_weight: float = 1.0
    real_pairs: tuple[tuple[Path, Path], ...] = ()
    real_every: int = 1
    real_num_disparities: int | None = None
    real_trains: str = "all"


def train_options(args: argparse.Namespace) -> TrainOptions:
    """The TrainOptions of parsed ``add_arguments`` flags."""
    values = {f.name: getattr(args, f.name) for f in fields(TrainOptions)}
    steps, scales, radii = (
        values[k] for k in ("refinement_steps", "camera_scales", "refinement_radii")
    )
    return TrainOptions(
        **{
            **values,
            "crop": tuple(values["crop"]),
            "max_disparity": tuple(values["max_disparity"]) if values["max_disparity"] else None,
            "refinement_steps": tuple(steps) if steps else None,
            "refinement_radii": tuple(radii) if radii else None,
            "camera_scales": tuple(scales) if scales else None,
            "real_pairs": tuple(tuple(pair) for pair in values["real_pairs"]),
        }
    )


def _check(options: TrainOptions) -> None:
    if options.phase == 1 and options.no_edge:
        raise ValueError("--phase 1 trains the edge branch; CP-RPN (--no-edge) has none")
    if options.phase not in RECIPES[options.preset]:
        raise ValueError(
            f"--phase {options.phase} has no recipe for --preset {options.preset}: its phases are "
            f"{', '.join(map(str, sorted(RECIPES[options.preset])))} (training/schedules.py)"
        )
    if options.minutes is not None and options.minutes <= 0:
        raise ValueError(f"--minutes {options.minutes:g}: expected a time > 0")
    low, high = options.max_disparity or (1.0, 1.0)
    if not 0 < low <= high:
        raise ValueError(f"--max-disparity {low:g} {high:g}: expected 0 < LO <= HI")
    if options.range_scope == "v2" and options.dataset != "synthetic-mix":
        raise ValueError(
            f"--range-scope v2 with --dataset {options.dataset}: it splits the range between "
            "the halves of synthetic-mix, so expected --dataset synthetic-mix"
        )
    if options.step_weight != 1.0 and (options.phase not in (4, 5) or options.step_weight < 1):
        raise ValueError(
            f"--step-weight {options.step_weight:g} with --phase {options.phase}: it weighs the "
            "camera refinement's L1 beside the depth steps, so expected --phase 4 or 5 and a "
            "weight >= 1"
        )
    if any(c % 64 for c in options.crop):
        raise ValueError(
            f"--crop {options.crop[0]} {options.crop[1]}: both must be multiples of 64"
        )
    if options.real_pairs and (options.phase != 5 or options.real_every < 1):
        raise ValueError(
            f"--real-pair with --phase {options.phase} --real-every {options.real_every}: real "
            "pairs join phase 5's steps, so expected --phase 5 and --real-every >= 1"
        )
    if options.real_trains != "all" and not options.real_pairs:
        raise ValueError(
            f"--real-trains {options.real_trains} without --real-pair: it chooses what the "
            "real-pair steps train, so expected at least one --real-pair LEFT RIGHT"
        )
    if options.confidence_width is not None and options.phase != 6:
        raise ValueError(
            f"--confidence-width with --phase {options.phase}: it sizes the head that phase 6 "
            "trains, so expected --phase 6"
        )


def camera_scales(options: TrainOptions, net: EdgeStereo) -> tuple[float, ...]:
    """The network's input scales of the camera phases, one per iteration in turn."""
    scales = options.camera_scales or (net.config.inference_scale,)
    if any(not 0.1 <= s <= 1.0 for s in scales):
        raise ValueError(f"--camera-scales {scales}: each must lie in 0.1..1.0")
    idle = [s for s in scales if not net.config.refines_camera_grid_at(s)]
    if options.phase in CAMERA_PHASES and idle:
        raise ValueError(
            f"--camera-scales {scales}: at {idle} the camera refinement has no work (this "
            f"network's 1/{net.config.finest_scale} estimate already lies on 1/2 of the camera)"
            ", so nothing there would train"
        )
    if options.phase == 5:
        for scale in scales:
            if any(c % 64 for c in scaled_size(*options.crop, scale)):
                raise ValueError(
                    f"--phase 5 --crop {options.crop[0]} {options.crop[1]}: the crop shrunk by "
                    f"the scale {scale} must be a multiple of 64 too, so the network's estimates "
                    "lie on the crop's grid (e.g. 256 512 at 0.5)"
                )
    return scales


def _resume(options: TrainOptions, net: EdgeStereo, optimizer: torch.optim.Optimizer) -> int:
    """With ``--resume``, the checkpoint's weights and optimizer state; returns its step."""
    if not options.resume:
        return 0
    path = latest_checkpoint(options.out, options.phase)
    if path is None:
        raise FileNotFoundError(
            f"--resume: no checkpoint {options.out / f'phase{options.phase}_last.pt'}"
        )
    state = load_checkpoint(path)
    net.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    return int(state["step"])


def _loader(options: TrainOptions, batch_size: int, rank: int, start: int) -> DataLoader:
    """Endless training pairs, seeded by the run's seed, the rank and the step it starts at."""
    data = training_pairs(
        options.dataset,
        options.seed * 1000 + rank * 100_003 + start,
        options.crop,
        None if options.photos is None else str(options.photos),
        options.max_disparity,
        options.range_prior,
        options.range_scope,
    )
    return DataLoader(
        data,
        batch_size=batch_size,
        num_workers=options.workers,
        persistent_workers=options.workers > 0,
        shuffle=False,
    )


class TrainingLog:
    """The CSV log (one row a step; a resumed run keeps the rows up to its checkpoint), the
    progress bar and the running loss and training EPE it shows."""

    def __init__(self, path: Path, start: int, iterations: int, phase: int, show: bool) -> None:
        kept = _log_rows_until(path, start)
        self._file = open(path, "w", newline="")
        self._csv = csv.writer(self._file)
        self._csv.writerow(LOG_COLUMNS)
        self._csv.writerows(kept)
        self._bar = tqdm(
            total=iterations,
            initial=start,
            disable=not show,
            desc=f"phase {phase}",
            dynamic_ncols=True,
        )
        self.phase = phase
        self.loss: float | None = None
        self.epe: float | None = None

    def step(
        self,
        step: int,
        loss: float,
        epe: float | None,
        lr: float,
        sec: float,
        held_out: str,
        real_loss: float | None = None,
    ) -> None:
        self.loss = loss if self.loss is None else 0.95 * self.loss + 0.05 * loss
        if epe is not None:
            self.epe = epe if self.epe is None else 0.95 * self.epe + 0.05 * epe
        running_epe = f"{self.epe:.4f}" if self.epe is not None else ""
        self._bar.set_postfix(
            loss=f"{self.loss:.3f}",
            epe=f"{self.epe:.2f}" if self.epe is not None else "-",
            lr=f"{lr:.1e}",
        )
        self._bar.update(1)
        real = "" if real_loss is None else f"{real_loss:.5f}"
        row = [step, self.phase, f"{loss:.5f}", running_epe, f"{lr:.3e}", f"{sec:.3f}"]
        row += [held_out, real]
        self._csv.writerow(row)
        self._file.flush()

    def close(self) -> None:
        self._bar.close()
        self._file.close()


def train_phase(options: TrainOptions) -> Path:
    """Run one phase, or its next ``minutes`` chunk; returns the path of the exported weights:
    OUT/phase<N>.safetensors once the phase is complete, else OUT/phase<N>_partial.safetensors."""
    _check(options)
    ctx = init_distributed(options.device)
    if options.threads:
        torch.set_num_threads(options.threads)
    recipe = RECIPES[options.preset][options.phase]
    iterations = options.iterations or recipe.iterations
    base_lr = options.lr or recipe.lr
    edge_weight = (
        recipe.edge_weight if options.edge_loss_weight is None else options.edge_loss_weight
    )
    torch.manual_seed(options.seed + ctx.rank)
    options.out.mkdir(parents=True, exist_ok=True)
    net = _initial_model(options, ctx)
    real = _real_pair_steps(options, net, ctx)
    scales = camera_scales(options, net)
    params = set_trainable(net, options.phase, options.freeze_backbone)
    optimizer = torch.optim.Adam(params, lr=base_lr, betas=(0.9, 0.999))
    start = _resume(options, net, optimizer)
    net.train().to(memory_format=torch.channels_last)
    model = (
        torch.nn.parallel.DistributedDataParallel(net, find_unused_parameters=True)
        if ctx.enabled
        else net
    )
    loader = _loader(options, options.batch_size or recipe.batch_size, ctx.rank, start)
    checkpoint = options.out / f"phase{options.phase}_last.pt"
    log = TrainingLog(
        options.out / f"phase{options.phase}_log.csv", start, iterations, options.phase, ctx.is_main
    )
    step, tick = start, time.perf_counter()
    deadline = tick + 60.0 * options.minutes if options.minutes else math.inf
    try:
        for batch in loader:
            if step >= iterations or time.perf_counter() > deadline:
                break
            batch = {
                k: v.to(ctx.device, non_blocking=True).contiguous(memory_format=torch.channels_last)
                for k, v in batch.items()
            }
            lr = learning_rate(recipe, step, iterations, base_lr)
            for group in optimizer.param_groups:
                group["lr"] = lr
            loss, pred = phase_loss(
                model,
                net,
                batch,
                options.phase,
                recipe.smoothness_weight,
                edge_weight,
                scales[step % len(scales)],
                step_weight=options.step_weight,
            )
            _update(optimizer, params, loss, options.grad_clip)
            step += 1
            real_loss = None
            if real is not None and real.due(step):
                with real.training(net) as real_params:
                    pair_loss = real.loss(net)
                    _update(optimizer, real_params, pair_loss, options.grad_clip)
                real_loss = float(pair_loss.detach())
            epe = _batch_epe(pred.detach(), batch["disparity"]) if pred is not None else None
            now = time.perf_counter()
            sec, tick = now - tick, now
            if ctx.is_main:
                held_out = _held_out_epe(options, net, step)
                log.step(step, float(loss.detach()), epe, lr, sec, held_out, real_loss)
                if step % options.checkpoint_every == 0 or step == iterations:
                    save_checkpoint(checkpoint, net, optimizer, step, options.phase)
    finally:
        log.close()
    weights = options.out / f"phase{options.phase}.safetensors"
    partial = options.out / f"phase{options.phase}_partial.safetensors"
    if step < iterations:
        weights = partial
    if ctx.is_main:
        save_checkpoint(checkpoint, net, optimizer, step, options.phase)
        metadata = {"phase": options.phase, "iterations": step, "dataset": options.dataset}
        if options.max_disparity is not None:
            metadata["max_disparity"] = "{:g} {:g}".format(*options.max_disparity)
        if options.range_prior != "uniform":
            metadata["range_prior"] = options.range_prior
        if options.range_scope != "all":
            metadata["range_scope"] = options.range_scope
        if options.step_weight != 1.0:
            metadata["step_weight"] = f"{options.step_weight:g}"
        if real is not None:
            metadata["real_pairs"] = ", ".join(real.names)
            metadata["real_every"] = str(options.real_every)
            metadata["real_trains"] = real.trains
        save_weights(net, weights, metadata=metadata)
        if weights != partial:
            partial.unlink(missing_ok=True)
    if ctx.enabled:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return weights


def _update(
    optimizer: torch.optim.Optimizer, params: list, loss: torch.Tensor, grad_clip: float
) -> None:
    """One optimizer step on ``loss``, its gradient's norm clipped to ``grad_clip`` (0: none)."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(params, grad_clip)
    optimizer.step()


def _real_pair_steps(
    options: TrainOptions, net: EdgeStereo, ctx: DistributedContext
) -> RealPairSteps | None:
    """The ``--real-pair`` steps, labelled by the network the run starts from (None: none)."""
    if not options.real_pairs:
        return None
    if ctx.enabled:
        raise ValueError(
            "--real-pair runs its steps on one process; expected a run without torchrun"
        )
    return RealPairSteps.prepare(
        net,
        options.real_pairs,
        options.real_every,
        options.seed,
        options.real_num_disparities,
        options.real_trains,
    )


def _held_out_epe(options: TrainOptions, net: EdgeStereo, step: int) -> str:
    """The held-out check every ``eval_every`` steps (phases 2-5), as the log writes it."""
    if options.phase == 1 or not options.eval_every or step % options.eval_every:
        return ""
    scale = net.config.inference_scale if options.phase in CAMERA_PHASES else 1.0
    return f"{evaluate_synthetic(net, options.crop, scale=scale):.4f}"


def run(args: argparse.Namespace) -> int:
    path = train_phase(train_options(args))
    if path.stem.endswith("_partial"):
        print(
            f"phase {args.phase} stopped after --minutes {args.minutes:g}: weights so far {path}; "
            "rerun with --resume to go on"
        )
    else:
        print(f"phase {args.phase} done: weights {path}")
    return 0
