# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Self-supervised adaptation of a trained network to unlabeled pairs from the user's camera.

A deviation from the paper, which trains on labeled data only. Each iteration runs the network
as the predictor does (``forward_at_scale``, the camera refinement in the loop) on one whole
pair, as the predictor sees it: on crops the network's output moves (by 1.3-1.9 px on average,
docs/MODEL.md), since a crop cuts matches out of view and changes what its context pyramid
pools over, and adapting on crops taught it that shift. Four terms
(docs/MODEL.md, "Adapting to a camera"):

- ``proxy``: a robust loss to StereoSGBM's confident pixels that the photometric evidence
  supports, by the rule of the node's ``sgbm_fusion`` (``stereo/fusion.py``): a label far from
  the base network's output is kept only where it explains the images clearly better, and a
  pair where SGBM is confident on too few pixels gives no labels (what few it has were mostly
  wrong, docs/MODEL.md);
- ``photometric``: SSIM + L1 reconstruction of the left view from the right (occlusions masked);
- ``smoothness``: the paper's edge-aware smoothness (Eq. 2) with the network's own edge map;
- ``distillation``: a robust loss to the base network's own output where SGBM gives no label,
  so that the network keeps what it did well there (walls, holes) and does not forget.

Every ``replay_every``-th iteration is instead one of ``REPLAY_SCENES`` labeled scenes of the
training generator (L1 to their ground truth, as training phase 5): rehearsal, so that a run
on a few pairs does not unlearn the scenes it was trained on.

The learning rate decays on a cosine from ``lr`` to a tenth of it over the run's budget.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np
import torch

from ..evaluation.confident_sgbm import confident_sgbm
from ..evaluation.metrics import ErrorCounts, error_counts
from ..model import EdgeStereo, StereoPredictor
from ..model.layers import resize_disparity
from ..model.losses import masked_l1
from ..model.predictor import image_to_tensor
from ..stereo.camera import search_range
from ..stereo.fusion import MIN_LABEL_FRACTION, sgbm_range, supported_labels
from .data import synthetic_pairs
from .forward import forward_at_scale
from .self_supervision import (
    normalised_smoothness,
    photometric_error,
    photometric_loss,
    robust_loss,
)

__all__ = [
    "AdaptError",
    "AdaptPair",
    "LossWeights",
    "AdaptSettings",
    "PreparedPair",
    "AdaptResult",
    "prepare_pairs",
    "check_labels",
    "PairSamples",
    "supported_labels",
    "adapt",
    "adaptation_loss",
    "replay_loss",
    "pair_scores",
    "settings_metadata",
    "MIN_LABEL_FRACTION",
]

REPLAY_SCENES = 32
REPLAY_SEED = 9_000_000  # apart from the training seeds and from HELD_OUT_SEED
REPLAY_SIZE = (256, 384)  # the generator's training size
LR_FLOOR = 0.1  # the cosine ends at this fraction of the learning rate


class AdaptError(ValueError):
    """The pairs cannot be adapted on: unequal sizes, too small, or too few confident pixels."""


@dataclass(frozen=True)
class AdaptPair:
    """A rectified pair (H x W x 3 uint8 RGB); ``disparity``: ground truth, for the report only."""

    left: np.ndarray
    right: np.ndarray
    name: str
    disparity: np.ndarray | None = None


@dataclass(frozen=True)
class LossWeights:
    """Weight of each term (module docstring)."""

    proxy: float = 1.0
    photometric: float = 1.0
    smoothness: float = 0.02
    distillation: float = 0.2


@dataclass(frozen=True)
class AdaptSettings:
    """The run's budget (``iterations``, else ``minutes`` of wall time) and its optimisation."""

    minutes: float = 10.0
    iterations: int | None = None
    lr: float = 5e-5
    replay_every: int = 2  # 0: no rehearsal
    seed: int = 0
    num_disparities: int | None = None  # SGBM's range; None: from the base network's output
    losses: LossWeights = field(default_factory=LossWeights)


@dataclass(frozen=True)
class PreparedPair:
    """A pair with StereoSGBM's confident pixels (NaN elsewhere), the labels trained on (those
    of them the evidence supports) and the base network's disparity."""

    pair: AdaptPair
    sgbm: np.ndarray
    labels: np.ndarray
    base: np.ndarray

    @property
    def label_fraction(self) -> float:
        return float(np.isfinite(self.labels).mean())


@dataclass
class AdaptResult:
    model: EdgeStereo
    iterations: int
    seconds: float
    losses: dict[str, float]  # running means of each term at the end


def _check_pairs(pairs: Sequence[AdaptPair]) -> None:
    if not pairs:
        raise AdaptError("no pairs to adapt on")
    for p in pairs:
        if p.left.shape != p.right.shape or p.left.ndim != 3 or p.left.dtype != np.uint8:
            raise AdaptError(
                f"pair {p.name}: expected two H x W x 3 uint8 images of one size, got "
                f"{p.left.dtype} {p.left.shape} and {p.right.dtype} {p.right.shape}"
            )
        if p.disparity is not None and p.disparity.shape != p.left.shape[:2]:
            raise AdaptError(
                f"pair {p.name}: ground truth is {p.disparity.shape}, the images {p.left.shape[:2]}"
            )
        if min(p.left.shape[:2]) < 64:
            raise AdaptError(
                f"pair {p.name}: {p.left.shape[1]}x{p.left.shape[0]} is too small "
                "(at least 64 px each way)"
            )


def prepare_pairs(
    model: EdgeStereo, pairs: Sequence[AdaptPair], num_disparities: int | None = None
) -> tuple[list[PreparedPair], int]:
    """Each pair with the base network's disparity and SGBM's proxy labels, and SGBM's range
    (``num_disparities``, or one that covers the base network's output)."""
    _check_pairs(pairs)
    predictor = StereoPredictor(copy.deepcopy(model))
    base = [predictor.predict(p.left, p.right)[0] for p in pairs]
    span = num_disparities or sgbm_range(
        base, search_range(model.config.max_displacement, predictor.inference_scale)
    )
    sgbm = [confident_sgbm(p.left, p.right, span) for p in pairs]
    prepared = [
        PreparedPair(p, c, supported_labels(p.left, p.right, c, b), b)
        for p, c, b in zip(pairs, sgbm, base)
    ]
    return prepared, span


def check_labels(prepared: Sequence[PreparedPair]) -> None:
    """Raise AdaptError where SGBM's supported labels cover too little of the pairs."""
    if not prepared:
        raise AdaptError("no pairs to adapt on")
    fraction = float(np.mean([p.label_fraction for p in prepared]))
    if fraction < MIN_LABEL_FRACTION:
        confident = 100 * float(np.mean([np.isfinite(p.sgbm).mean() for p in prepared]))
        raise AdaptError(
            f"StereoSGBM is confident on {confident:.1f} % of the pixels and {100 * fraction:.1f}"
            f" % are kept as labels; at least {100 * MIN_LABEL_FRACTION:.0f} % are needed: are "
            "the pairs rectified, textured and in left, right order?"
        )


class PairSamples:
    """Random prepared pairs as tensors, with one brightness change for both views."""

    def __init__(self, prepared: Sequence[PreparedPair], seed: int) -> None:
        self.prepared = prepared
        self.rng = np.random.default_rng(seed)
        self.images = [
            (image_to_tensor(p.pair.left), image_to_tensor(p.pair.right)) for p in prepared
        ]

    def sample(self) -> dict[str, torch.Tensor]:
        index = int(self.rng.integers(len(self.prepared)))
        item, (left, right) = self.prepared[index], self.images[index]
        gain, gamma = self.rng.uniform(0.8, 1.2), self.rng.uniform(0.8, 1.25)
        views = [
            (v**gamma * gain).clamp(0, 1).contiguous(memory_format=torch.channels_last)
            for v in (left, right)
        ]
        labels, base = (torch.from_numpy(m)[None, None] for m in (item.labels, item.base))
        return {"left": views[0], "right": views[1], "labels": labels, "base": base}


def adaptation_loss(net: EdgeStereo, batch: dict[str, torch.Tensor], weights: LossWeights):
    """The weighted sum of the four terms on one pair, and each term's value."""
    out = forward_at_scale(net, batch["left"], batch["right"], net.config.inference_scale)
    labels = batch["labels"]
    disp = resize_disparity(out.disparity, tuple(labels.shape[-2:]))  # as the predictor upsamples
    labelled = torch.isfinite(labels)
    terms = {
        "proxy": robust_loss(disp, labels, labelled),
        "photometric": photometric_loss(batch["left"], batch["right"], disp),
        "distillation": robust_loss(disp, batch["base"], ~labelled),
    }
    if out.edge is not None:
        terms["smoothness"] = normalised_smoothness(disp, out.edge.detach())
    total = sum(getattr(weights, name) * value for name, value in terms.items())
    return total, {name: float(value.detach()) for name, value in terms.items()}


def replay_loss(net: EdgeStereo, scene: dict[str, torch.Tensor]) -> torch.Tensor:
    """L1 of the network's output, as the predictor runs it, to a labeled scene's ground truth."""
    out = forward_at_scale(net, scene["left"], scene["right"], net.config.inference_scale)
    gt = scene["disparity"]
    return masked_l1(resize_disparity(out.disparity, tuple(gt.shape[-2:])), gt)


def _replay_scenes(count: int) -> list[dict[str, torch.Tensor]]:
    data = synthetic_pairs(REPLAY_SEED, REPLAY_SIZE)
    keys = ("left", "right", "disparity")
    return [
        {k: data[i][k][None].contiguous(memory_format=torch.channels_last) for k in keys}
        for i in range(count)
    ]


def _progress(settings: AdaptSettings, step: int, elapsed: float) -> float:
    if settings.iterations is not None:
        return step / settings.iterations
    return elapsed / (60.0 * settings.minutes)


def adapt(
    model: EdgeStereo,
    prepared: Sequence[PreparedPair],
    settings: AdaptSettings = AdaptSettings(),
    on_step: Callable[[int, float, dict[str, float]], None] | None = None,
) -> AdaptResult:
    """Adapt a copy of ``model`` on ``prepared`` within the settings' budget; ``on_step(step,
    progress, losses)`` follows each iteration."""
    check_labels(prepared)
    if settings.replay_every == 1 or settings.replay_every < 0:
        raise AdaptError(f"replay_every must be 0 (off) or at least 2, got {settings.replay_every}")
    torch.manual_seed(settings.seed)
    net = copy.deepcopy(model).train().to(memory_format=torch.channels_last)
    params = [p for p in net.parameters() if p.requires_grad]
    optimizer = torch.optim.Adam(params, lr=settings.lr)
    samples = PairSamples(prepared, settings.seed)
    replay = _replay_scenes(REPLAY_SCENES) if settings.replay_every else []
    running: dict[str, float] = {}
    step, start = 0, time.perf_counter()
    while (done := _progress(settings, step, time.perf_counter() - start)) < 1.0:
        for group in optimizer.param_groups:
            group["lr"] = settings.lr * (
                LR_FLOOR + (1 - LR_FLOOR) * 0.5 * (1 + math.cos(math.pi * done))
            )
        if replay and step % settings.replay_every == settings.replay_every - 1:
            loss = replay_loss(net, replay[(step // settings.replay_every) % len(replay)])
            terms = {"replay": float(loss.detach())}
        else:
            loss, terms = adaptation_loss(net, samples.sample(), settings.losses)
            terms["total"] = float(loss.detach())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        step += 1
        for name, value in terms.items():
            running[name] = value if name not in running else 0.95 * running[name] + 0.05 * value
        if on_step is not None:
            on_step(step, done, running)
    return AdaptResult(net.eval(), step, time.perf_counter() - start, running)


def _agreement(disparity: np.ndarray, labels: np.ndarray) -> ErrorCounts:
    """Error counts against the confident SGBM pixels (the labels as ground truth)."""
    return error_counts(disparity, np.where(np.isfinite(labels), labels, 0.0).astype(np.float32))


def _photometric(pair: AdaptPair, disparity: np.ndarray) -> tuple[float, int]:
    """Sum of the photometric error over the pixels the right view sees, and their count."""
    with torch.no_grad():
        error, mask = photometric_error(
            image_to_tensor(pair.left),
            image_to_tensor(pair.right),
            torch.from_numpy(disparity)[None, None],
        )
    return float((error * mask).sum()), int(mask.sum())


def pair_scores(prepared: Sequence[PreparedPair], disparities: Sequence[np.ndarray]) -> dict:
    """Pooled scores of ``disparities`` on ``prepared``: agreement with the proxy labels (EPE,
    bad-1), mean photometric error and, where every pair has ground truth, EPE, bad-1, bad-3."""
    agreement, truth = ErrorCounts(), ErrorCounts()
    photo_sum, photo_count = 0.0, 0
    for item, disp in zip(prepared, disparities):
        agreement += _agreement(disp, item.sgbm)
        total, count = _photometric(item.pair, disp)
        photo_sum, photo_count = photo_sum + total, photo_count + count
        if item.pair.disparity is not None:
            truth += error_counts(disp, item.pair.disparity)
    summary = agreement.summary()
    scores = {
        "sgbm_epe": summary.epe,
        "sgbm_bad1": summary.bad1,
        "photometric": photo_sum / max(photo_count, 1),
    }
    if all(item.pair.disparity is not None for item in prepared):
        gt = truth.summary()
        scores.update(gt_epe=gt.epe, gt_bad1=gt.bad1, gt_bad3=gt.bad3)
    return scores


def settings_metadata(settings: AdaptSettings) -> dict:
    """The settings as flat strings for a weights file's metadata (``adapt_budget``: the
    iterations or minutes asked for)."""
    values = asdict(settings)
    values["losses"] = ", ".join(f"{k} {v:g}" for k, v in values.pop("losses").items())
    iterations, minutes = values.pop("iterations"), values.pop("minutes")
    del values["num_disparities"]  # the range used is recorded by the caller
    values["budget"] = f"{iterations} iterations" if iterations else f"{minutes:g} minutes"
    return {f"adapt_{k}": str(v) for k, v in values.items()}
