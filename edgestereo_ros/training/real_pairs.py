# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Real pairs inside phase 5 (a deviation, not in the paper): after every ``every``-th synthetic
step, one step of ``edgestereo adapt``'s self-supervised loss on one of a camera's unlabeled
pairs, so that the network learns the real camera while the synthetic scenes' ground truth keeps
what it knows; adapt on its own forgets those scenes (docs/MODEL.md, "Real pairs in every
synthetic step")."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import torch

from ..model import EdgeStereo
from .adapt import read_pairs
from .adaptation import LossWeights, PairSamples, adaptation_loss, check_labels, prepare_pairs

__all__ = ["RealPairSteps"]


@dataclass
class RealPairSteps:
    """The prepared pairs (SGBM's supported labels, the initial network's output to distil),
    drawn at random, and how often a step of their loss follows a synthetic one."""

    samples: PairSamples
    every: int
    names: list[str]
    weights: LossWeights = field(default_factory=LossWeights)

    @classmethod
    def prepare(
        cls,
        model: EdgeStereo,
        paths: Sequence[tuple[Path, Path]],
        every: int,
        seed: int,
        num_disparities: int | None = None,
    ) -> RealPairSteps:
        """Read the pairs and label them with ``model``, the network the run starts from (SGBM
        over ``num_disparities``, or a range that covers the network's output)."""
        pairs = read_pairs(list(paths), None)
        prepared, _ = prepare_pairs(model, pairs, num_disparities)
        check_labels(prepared)
        return cls(PairSamples(prepared, seed), every, [p.name for p in pairs])

    def due(self, step: int) -> bool:
        """Whether a real-pair step follows synthetic step ``step`` (counted from 1)."""
        return step % self.every == 0

    def loss(self, net: EdgeStereo) -> torch.Tensor:
        """The adaptation loss of one random pair, the network run as the predictor runs it."""
        return adaptation_loss(net, self.samples.sample(), self.weights)[0]
