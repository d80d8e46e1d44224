"""``edgestereo train``: the three-phase training of Sec. 3.5 / 4.4.

Phase 1 trains HED_beta with the class-balanced cross-entropy; phase 2 the disparity branch
with the edge-only layers frozen, deep supervision of L1 + lambda_ds * edge-aware smoothness;
phase 3 all layers with L1 deep supervision. The paper keeps an ImageNet VGG-16 backbone
frozen throughout; none exists here, so the backbone is trained unless ``--freeze-backbone``
(use with ``--backbone-weights``, a torchvision VGG-16 state dict).

Phase 4 (a deviation, see model/camera_refinement.py) trains the camera refinement alone with
every other layer frozen, on camera-size crops: the network runs on them shrunk by the preset's
``inference_scale``, as the predictor runs it, and the refinement's two estimates are supervised
with L1 at the camera's size.

Phase 5 (a deviation as well) trains every layer together on such crops: the network's
per-scale estimates (upsampled to the crop), its cost prior and the refinement's two estimates
are all supervised at the camera's size, so the network learns what the refinement needs; the
edge loss is kept beside them as in phase 3.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader
from tqdm import tqdm

from ..model import EdgeStereo, build_model, load_weights, save_weights
from ..model.backbone import TORCHVISION_VGG16_LAYERS
from ..model.losses import deep_supervision, edge_supervision, masked_l1, valid_mask
from ..model.layers import resize_disparity
from ..model.padding import InputPadder
from ..model.predictor import resize_image, scaled_size
from ..data.synthetic import HELD_OUT_SEED
from .checkpoint import latest_checkpoint, load_checkpoint, save_checkpoint
from .data import synthetic_pairs, training_pairs
from .distributed import DistributedContext, init_distributed
from .schedules import RECIPES, learning_rate

__all__ = [
    "add_arguments",
    "run",
    "train_phase",
    "phase_loss",
    "network_loss",
    "forward_at_scale",
    "refinement_loss",
    "load_vgg16_backbone",
    "warm_start",
    "COST_PRIOR_WEIGHT",
]

CAMERA_PHASES = (4, 5)  # phases on camera-size crops, the network on them shrunk by inference_scale
# L1 weight of the soft-argmin cost prior (deviation, see model/edgestereo.py)
COST_PRIOR_WEIGHT = 0.5


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--phase",
        type=int,
        choices=(1, 2, 3, 4, 5),
        required=True,
        help="1-3: Sec. 3.5; 4: the camera refinement alone; 5: every layer, the refinement in "
        "the loop",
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
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--threads", type=int, help="torch intra-op threads")
    parser.add_argument("--device", default="auto", help="auto, cpu or cuda")
    parser.add_argument("--freeze-backbone", action="store_true")
    parser.add_argument(
        "--backbone-weights", type=Path, help="torchvision VGG-16 state dict for conv1-conv5"
    )
    parser.add_argument("--checkpoint-every", type=int, default=250)
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--grad-clip", type=float, default=1.0)
    parser.add_argument(
        "--edge-loss-weight",
        type=float,
        help="phase 3: weight of the edge loss beside L1 (recipe default; the paper uses none)",
    )


def load_vgg16_backbone(model: EdgeStereo, path: Path) -> None:
    """Copy torchvision ``vgg16().state_dict()`` conv weights into the backbone and HED_beta."""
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
    the camera refinement; phase 4: the camera refinement alone; phase 5: all."""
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
    for name, param in model.named_parameters():
        in_backbone = name.startswith("backbone.")
        in_edge = name.startswith("edge_branch.")
        in_refinement = name.startswith("camera_refinement.")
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


def forward_at_scale(model: torch.nn.Module, left: torch.Tensor, right: torch.Tensor, scale: float):
    """The network on the pair shrunk by ``scale`` (as ``StereoPredictor`` runs it), its camera
    refinement, where it has work at that scale, on the pair itself."""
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
    return model(*network, *camera)


def refinement_loss(refinements: list[torch.Tensor], gt: torch.Tensor) -> torch.Tensor:
    """Phases 4 and 5: L1 of each camera-refinement estimate upsampled to
    the ground truth's size."""
    mask = valid_mask(gt)
    return sum(masked_l1(resize_disparity(d, tuple(gt.shape[-2:])), gt, mask) for d in refinements)


def phase_loss(
    model: torch.nn.Module,
    net: EdgeStereo,
    batch: dict,
    phase: int,
    smoothness_weight: float,
    edge_weight: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Loss of one batch and the full-size disparity prediction (None in phase 1).

    ``edge_weight`` (phases 3 and 5) keeps the class-balanced edge loss beside L1, a deviation
    from Sec. 3.5 that keeps the published edge map sharp while the shared layers move."""
    if phase == 1:
        label = batch["edge"]
        edges = net.detect_edges(batch["left"])
        return edge_supervision(edges.side_logits + [edges.fused_logits], label), None
    if phase == 4:
        out = forward_at_scale(model, batch["left"], batch["right"], net.config.inference_scale)
        return refinement_loss(out.refinements, batch["disparity"]), out.disparity
    if phase == 5:
        out = forward_at_scale(model, batch["left"], batch["right"], net.config.inference_scale)
        loss = network_loss(out, batch, smoothness_weight=0.0, edge_weight=edge_weight)
        return loss + refinement_loss(out.refinements, batch["disparity"]), out.disparity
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
    loss = deep_supervision(out.disparities, gt, edge=edge, smoothness_weight=smoothness_weight)
    if out.cost_prior is not None:
        prior = resize_disparity(out.cost_prior, InputPadder(*gt.shape[-2:]).padded_size)[
            ..., : gt.shape[-2], : gt.shape[-1]
        ]
        loss = loss + COST_PRIOR_WEIGHT * masked_l1(prior, gt)
    if edge_weight > 0 and out.edge_logits is not None and "edge" in batch:
        label = batch["edge"]
        size = tuple(out.edge_logits[0].shape[-2:])
        loss = loss + edge_weight * edge_supervision(
            out.edge_logits,
            label if tuple(label.shape[-2:]) == size else F.adaptive_max_pool2d(label, size),
        )
    return loss


LOG_COLUMNS = ["step", "phase", "loss", "train_epe", "lr", "sec_per_it", "eval_epe"]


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


def _initial_model(args, ctx: DistributedContext) -> EdgeStereo:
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
    return model.to(ctx.device)


def train_phase(args) -> Path:
    """Run one phase; returns the path of the exported weights (OUT/phase<N>.safetensors)."""
    ctx = init_distributed(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.phase == 1 and args.no_edge:
        raise ValueError("--phase 1 trains the edge branch; CP-RPN (--no-edge) has none")
    if any(c % 64 for c in args.crop):
        raise ValueError(f"--crop {args.crop[0]} {args.crop[1]}: both must be multiples of 64")
    recipe = RECIPES[args.preset][args.phase]
    iterations = args.iterations or recipe.iterations
    batch_size = args.batch_size or recipe.batch_size
    base_lr = args.lr or recipe.lr
    edge_weight = recipe.edge_weight if args.edge_loss_weight is None else args.edge_loss_weight
    torch.manual_seed(args.seed + ctx.rank)
    out_dir: Path = args.out
    out_dir.mkdir(parents=True, exist_ok=True)

    net = _initial_model(args, ctx)
    if args.phase == 5 and any(c % 64 for c in scaled_size(*args.crop, net.config.inference_scale)):
        raise ValueError(
            f"--phase 5 --crop {args.crop[0]} {args.crop[1]}: the crop shrunk by the network's "
            f"inference_scale ({net.config.inference_scale}) must be a multiple of 64 too, so its "
            "estimates lie on the crop's grid (e.g. 256 512 at 0.5)"
        )
    params = set_trainable(net, args.phase, args.freeze_backbone)
    optimizer = torch.optim.Adam(params, lr=base_lr, betas=(0.9, 0.999))
    start = 0
    resume_from = latest_checkpoint(out_dir, args.phase) if args.resume else None
    if args.resume and resume_from is None:
        raise FileNotFoundError(f"--resume: no checkpoint {out_dir / f'phase{args.phase}_last.pt'}")
    if resume_from is not None:
        state = load_checkpoint(resume_from)
        net.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        start = state["step"]
    net.train().to(memory_format=torch.channels_last)
    model = (
        torch.nn.parallel.DistributedDataParallel(net, find_unused_parameters=True)
        if ctx.enabled
        else net
    )

    data = training_pairs(
        args.dataset,
        args.seed * 1000 + ctx.rank * 100_003 + start,
        tuple(args.crop),
        None if args.photos is None else str(args.photos),
    )
    loader = DataLoader(
        data,
        batch_size=batch_size,
        num_workers=args.workers,
        persistent_workers=args.workers > 0,
        shuffle=False,
    )
    log_path = out_dir / f"phase{args.phase}_log.csv"
    kept = _log_rows_until(log_path, start)
    log_file = open(log_path, "w", newline="")
    log = csv.writer(log_file)
    log.writerow(LOG_COLUMNS)
    log.writerows(kept)
    bar = tqdm(
        total=iterations,
        initial=start,
        disable=not ctx.is_main,
        desc=f"phase {args.phase}",
        dynamic_ncols=True,
    )
    running_loss, running_epe = None, None
    step, tick = start, time.perf_counter()
    try:
        for batch in loader:
            if step >= iterations:
                break
            batch = {
                k: v.to(ctx.device, non_blocking=True).contiguous(memory_format=torch.channels_last)
                for k, v in batch.items()
            }
            lr = learning_rate(recipe, step, iterations, base_lr)
            for group in optimizer.param_groups:
                group["lr"] = lr
            loss, pred = phase_loss(
                model, net, batch, args.phase, recipe.smoothness_weight, edge_weight
            )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if args.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, args.grad_clip)
            optimizer.step()
            step += 1
            value = float(loss.detach())
            running_loss = value if running_loss is None else 0.95 * running_loss + 0.05 * value
            if pred is not None:
                epe = _batch_epe(pred.detach(), batch["disparity"])
                running_epe = epe if running_epe is None else 0.95 * running_epe + 0.05 * epe
            now = time.perf_counter()
            sec, tick = now - tick, now
            eval_epe = ""
            if ctx.is_main and args.phase > 1 and args.eval_every and step % args.eval_every == 0:
                scale = net.config.inference_scale if args.phase in CAMERA_PHASES else 1.0
                eval_epe = f"{evaluate_synthetic(net, tuple(args.crop), scale=scale):.4f}"
            if ctx.is_main:
                bar.set_postfix(
                    loss=f"{running_loss:.3f}",
                    epe=f"{running_epe:.2f}" if running_epe is not None else "-",
                    lr=f"{lr:.1e}",
                )
                bar.update(1)
                log.writerow(
                    [
                        step,
                        args.phase,
                        f"{value:.5f}",
                        f"{running_epe:.4f}" if running_epe is not None else "",
                        f"{lr:.3e}",
                        f"{sec:.3f}",
                        eval_epe,
                    ]
                )
                log_file.flush()
                if step % args.checkpoint_every == 0 or step == iterations:
                    save_checkpoint(
                        out_dir / f"phase{args.phase}_last.pt", net, optimizer, step, args.phase
                    )
    finally:
        bar.close()
        log_file.close()
    weights = out_dir / f"phase{args.phase}.safetensors"
    if ctx.is_main:
        save_checkpoint(out_dir / f"phase{args.phase}_last.pt", net, optimizer, step, args.phase)
        save_weights(
            net,
            weights,
            metadata={"phase": args.phase, "iterations": step, "dataset": args.dataset},
        )
    if ctx.enabled:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
    return weights


def run(args) -> int:
    path = train_phase(args)
    print(f"phase {args.phase} done: weights {path}")
    return 0
