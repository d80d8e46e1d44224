# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Per-preset training recipes (paper Sec. 4.4 for ``paper``; CPU-sized for ``lite``).

Phase 4 (no counterpart in the paper) trains the camera refinement alone, the rest frozen;
phase 5 (neither) every layer with the refinement in the loop; phase 6 (neither) the confidence
head alone, the rest frozen; phase 7 (neither) the convex upsampling alone, the rest frozen."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["PhaseRecipe", "RECIPES", "learning_rate"]


@dataclass(frozen=True)
class PhaseRecipe:
    iterations: int
    batch_size: int
    lr: float
    schedule: str  # "steps": lr * gamma at each milestone; "cosine": warm-up, flat, cosine decay
    milestones: tuple[int, ...] = ()
    gamma: float = 0.1
    warmup: int = 0
    decay_start: float = 0.6  # cosine: fraction of iterations after which the decay begins
    final_lr_fraction: float = 0.05
    smoothness_weight: float = 0.0  # lambda_ds
    edge_weight: float = 0.0  # phase 3: weight of the edge loss kept beside L1 (0 in the paper)


RECIPES: dict[str, dict[int, PhaseRecipe]] = {
    "paper": {
        1: PhaseRecipe(30_000, 12, 1e-6, "steps", (15_000, 25_000), 0.1),
        2: PhaseRecipe(400_000, 2, 1e-4, "steps", (), 1.0, smoothness_weight=0.1),
        3: PhaseRecipe(600_000, 2, 1e-4, "steps", (300_000, 500_000), 0.5),
        4: PhaseRecipe(100_000, 2, 1e-4, "steps", (50_000, 80_000), 0.5),
        5: PhaseRecipe(100_000, 2, 1e-5, "steps", (50_000, 80_000), 0.5),
        6: PhaseRecipe(20_000, 4, 1e-3, "steps", (10_000, 15_000), 0.1),
        7: PhaseRecipe(20_000, 4, 1e-3, "steps", (10_000, 15_000), 0.1),
    },
    "lite": {
        1: PhaseRecipe(100, 8, 1e-3, "cosine", warmup=20, decay_start=0.5),
        2: PhaseRecipe(
            3_000,
            4,
            1e-3,
            "cosine",
            warmup=100,
            decay_start=0.7,
            final_lr_fraction=0.2,
            smoothness_weight=0.1,
        ),
        3: PhaseRecipe(
            7_250,
            4,
            5e-4,
            "cosine",
            warmup=50,
            decay_start=0.3,
            final_lr_fraction=0.1,
            edge_weight=0.5,
        ),
        4: PhaseRecipe(
            8_000, 4, 1e-3, "cosine", warmup=50, decay_start=0.7, final_lr_fraction=0.01
        ),
        5: PhaseRecipe(
            1_800,
            2,
            1e-4,
            "cosine",
            warmup=50,
            decay_start=0.3,
            final_lr_fraction=0.05,
            edge_weight=0.5,
        ),
        6: PhaseRecipe(
            3_000, 4, 1e-3, "cosine", warmup=50, decay_start=0.5, final_lr_fraction=0.05
        ),
        7: PhaseRecipe(
            3_000, 4, 1e-3, "cosine", warmup=50, decay_start=0.5, final_lr_fraction=0.05
        ),
    },
    # from scratch on camera-size crops: the phases of lite, phase 2 and 3 long enough to run in
    # chunks over several sittings (--minutes; scripts/train_quarter.sh)
    "quarter": {
        1: PhaseRecipe(300, 8, 1e-3, "cosine", warmup=20, decay_start=0.5),
        2: PhaseRecipe(
            6_000,
            4,
            1e-3,
            "cosine",
            warmup=200,
            decay_start=0.7,
            final_lr_fraction=0.2,
            smoothness_weight=0.1,
        ),
        3: PhaseRecipe(
            30_000,
            4,
            5e-4,
            "cosine",
            warmup=50,
            decay_start=0.4,
            final_lr_fraction=0.05,
            edge_weight=0.5,
        ),
    },
}


def learning_rate(recipe: PhaseRecipe, step: int, iterations: int, base_lr: float) -> float:
    """Learning rate at ``step`` (0-based) of a phase of ``iterations`` steps."""
    if recipe.schedule == "steps":
        return base_lr * recipe.gamma ** sum(step >= m for m in recipe.milestones)
    if step < recipe.warmup:
        return base_lr * (step + 1) / recipe.warmup
    start = int(recipe.decay_start * iterations)
    if step < start:
        return base_lr
    progress = (step - start) / max(iterations - start, 1)
    low = base_lr * recipe.final_lr_fraction
    return low + 0.5 * (base_lr - low) * (1 + math.cos(math.pi * min(progress, 1.0)))
