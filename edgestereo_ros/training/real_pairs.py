# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Real pairs inside phase 5 (a deviation, not in the paper): after every ``every``-th synthetic
step, one step of ``edgestereo adapt``'s self-supervised loss on one of a camera's unlabeled
pairs, so that the network learns the real camera while the synthetic scenes' ground truth keeps
what it knows; adapt on its own forgets those scenes (docs/MODEL.md, "Real pairs in every
synthetic step"). With ``trains`` "camera-refinement" the real steps train only the stages on the
camera's grid (the camera refinement and its convex upsampling, phase 4's layers), which see the
camera's own pixels: the rest of the network learns from the synthetic scenes alone."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import torch

from ..model import EdgeStereo
from .adapt import read_pairs
from .adaptation import LossWeights, PairSamples, adaptation_loss, check_labels, prepare_pairs

__all__ = ["RealPairSteps", "REAL_TRAINS"]

# what a real-pair step may train: every trainable layer, or the camera-grid stages alone
REAL_TRAINS = ("all", "camera-refinement")
CAMERA_GRID_STAGES = ("camera_refinement.", "convex_upsampling.")


@dataclass
class RealPairSteps:
    """The prepared pairs (SGBM's supported labels, the initial network's output to distil),
    drawn at random, and how often a step of their loss follows a synthetic one."""

    samples: PairSamples
    every: int
    names: list[str]
    trains: str = "all"
    weights: LossWeights = field(default_factory=LossWeights)

    @classmethod
    def prepare(
        cls,
        model: EdgeStereo,
        paths: Sequence[tuple[Path, Path]],
        every: int,
        seed: int,
        num_disparities: int | None = None,
        trains: str = "all",
    ) -> RealPairSteps:
        """Read the pairs and label them with ``model``, the network the run starts from (SGBM
        over ``num_disparities``, or a range that covers the network's output)."""
        if trains not in REAL_TRAINS:
            raise ValueError(f"--real-trains {trains}: expected one of {', '.join(REAL_TRAINS)}")
        pairs = read_pairs(list(paths), None)
        prepared, _ = prepare_pairs(model, pairs, num_disparities)
        check_labels(prepared)
        return cls(PairSamples(prepared, seed), every, [p.name for p in pairs], trains)

    def due(self, step: int) -> bool:
        """Whether a real-pair step follows synthetic step ``step`` (counted from 1)."""
        return step % self.every == 0

    def loss(self, net: EdgeStereo) -> torch.Tensor:
        """The adaptation loss of one random pair, the network run as the predictor runs it."""
        return adaptation_loss(net, self.samples.sample(), self.weights)[0]

    @contextmanager
    def training(self, net: EdgeStereo) -> Iterator[list[torch.nn.Parameter]]:
        """Within it, only the parameters a real-pair step trains require a gradient; yields
        them. The others keep their flags afterwards, and Adam leaves a parameter without a
        gradient as it is."""
        trainable = [(n, p) for n, p in net.named_parameters() if p.requires_grad]
        held = [p for n, p in trainable if not self._trains(n)]
        for param in held:
            param.requires_grad_(False)
        try:
            yield [p for n, p in trainable if self._trains(n)]
        finally:
            for param in held:
                param.requires_grad_(True)

    def _trains(self, name: str) -> bool:
        return self.trains == "all" or name.startswith(CAMERA_GRID_STAGES)
