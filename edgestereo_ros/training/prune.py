# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo prune``: a network cut back to stage S's camera-grid stages (a deviation).

Issue 20 asks for a predictor no slower than stage S's. Every camera-grid module grown since S
(further residual steps, the best-match search, f_2's residual blocks, the convex upsampling,
the step median) bought accuracy with time; ``pruned`` removes them from a trained network and
keeps every other tensor, so a short fine-tune can teach what is left to do their work
(docs/MODEL.md, "A network in stage S's time"). It undoes ``train``'s growth flags exactly.
``--no-half-step`` also drops the 1/2 step and the confidence head that reads it, so that its
time can go to the step median (docs/MODEL.md, "The 1/2 step traded for the step median").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..model import EdgeStereo, load_weights, save_weights
from ..model.weights import CONFIG_KEY, WeightsError

__all__ = ["pruned", "prune_weights", "add_arguments", "run", "STAGE_S_CAMERA_GRID", "QUARTER_ONLY"]

# the camera-grid fields of stage S's architecture, which ``pruned`` sets
STAGE_S_CAMERA_GRID = dict(
    camera_refinement_steps=(1, 1),
    camera_refinement_search=0,
    camera_refinement_half_depth=1,
    convex_upsampling=0,
    step_median=0,
)
# what ``--no-half-step`` sets besides: d_4 goes to the camera grid; the head that reads d_2 goes
QUARTER_ONLY = dict(camera_refinement_steps=(1, 0), confidence_head=0)


def pruned(model: EdgeStereo, half_step: bool = True) -> EdgeStereo:
    """A copy of ``model`` with stage S's camera-grid stages: one residual step per scale, no
    search, f_2 one convolution, bilinear upsampling, no step median; without ``half_step``, no
    1/2 step and no confidence head either. Every kept tensor is ``model``'s; the 1/4 blocks'
    first convolution keeps its leading input channels (the search's two come last,
    ``CameraRefinement``)."""
    if model.camera_refinement is None:
        raise ValueError(
            "this network has no camera refinement (camera_refinement = "
            f"{model.config.camera_refinement}): there is nothing to prune"
        )
    fields = STAGE_S_CAMERA_GRID if half_step else {**STAGE_S_CAMERA_GRID, **QUARTER_ONLY}
    cut = EdgeStereo(model.config.replace(**fields))
    own = cut.state_dict()
    for name, value in model.state_dict().items():
        if name in own:
            own[name].copy_(value[:, : own[name].shape[1]] if value.dim() > 1 else value)
    return cut.eval()


def prune_weights(path: Path, out: Path, half_step: bool = True) -> Path:
    """Write ``pruned`` of the network in ``path`` to ``out``, its metadata kept and
    ``pruned_from`` naming the source file."""
    model, meta = load_weights(path)
    kept = {k: v for k, v in meta.items() if k != CONFIG_KEY}
    return save_weights(pruned(model, half_step), out, {**kept, "pruned_from": Path(path).name})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("weights", type=Path, help="weights file to prune (.safetensors)")
    parser.add_argument("out", type=Path, help="weights file to write (.safetensors)")
    parser.add_argument(
        "--no-half-step",
        dest="half_step",
        action="store_false",
        help="also drop the 1/2 step and the confidence head that reads it: d_4 is upsampled "
        "to the camera grid",
    )


def run(args: argparse.Namespace) -> int:
    try:
        path = prune_weights(args.weights, args.out, args.half_step)
    except (WeightsError, ValueError, OSError) as exc:
        print(f"edgestereo prune: error: {args.weights}: {exc}", file=sys.stderr)
        return 2
    stages = "stage S's camera-grid stages" + ("" if args.half_step else " without the 1/2 step")
    print(f"wrote {path}: {stages}")
    return 0
