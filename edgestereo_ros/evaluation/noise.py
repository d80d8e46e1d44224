# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""How far a difference on one real pair lies from noise: a paired block bootstrap.

Two predictions of the same pair are compared on its ground truth. The image is cut into
square tiles; each bootstrap draw resamples the tiles with replacement and recomputes the
difference in EPE and bad-3 (candidate minus base) over the drawn pixels. Tiles rather than
pixels, because errors come in regions (a surface, a depth step), so pixels are far from
independent (the moving-block bootstrap of Künsch, Ann. Statist. 1989, on a grid). The
interval says how much the difference depends on which parts of the scene the pair happens to
hold; it cannot say how a second scene would differ, so it is a floor on the noise, not its
whole size.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .metrics import valid_mask

__all__ = ["Difference", "block_bootstrap", "TILE", "DRAWS"]

TILE = 50  # px: Motorcycle's 741 x 500 in 15 x 10 tiles, each about a surface's size
DRAWS = 2000


class Difference(NamedTuple):
    """Candidate minus base in one metric (px for EPE, points for bad-3), with the central
    ``level`` interval of its bootstrap distribution."""

    metric: str
    delta: float
    low: float
    high: float
    level: float

    def clear(self) -> bool:
        """Whether the interval excludes no change."""
        return self.low > 0 or self.high < 0

    def text(self) -> str:
        unit = " px" if self.metric == "EPE" else " points"
        return (
            f"{self.metric} {self.delta:+.3f}{unit} "
            f"({100 * self.level:g} % interval {self.low:+.3f} to {self.high:+.3f})"
        )


def _tile_sums(values: np.ndarray, tile: int) -> np.ndarray:
    """Sums of ``values`` [H, W] over tile x tile squares (partial ones at the edges)."""
    h, w = values.shape
    padded = np.zeros((-(-h // tile) * tile, -(-w // tile) * tile))
    padded[:h, :w] = values
    return padded.reshape(padded.shape[0] // tile, tile, -1, tile).sum(axis=(1, 3)).ravel()


def block_bootstrap(
    base: np.ndarray,
    candidate: np.ndarray,
    gt: np.ndarray,
    tile: int = TILE,
    draws: int = DRAWS,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[Difference, Difference]:
    """The EPE and bad-3 differences of two dense H x W predictions against ``gt`` (invalid <= 0
    or non-finite), each with its bootstrap interval over tile x tile squares."""
    if not base.shape == candidate.shape == gt.shape:
        raise ValueError(
            f"expected two predictions and ground truth of one H x W shape, got {base.shape}, "
            f"{candidate.shape} and {gt.shape}"
        )
    if tile < 1 or draws < 1 or not 0 < level < 1:
        raise ValueError(
            f"expected tile >= 1, draws >= 1, 0 < level < 1; got {tile}, {draws}, {level}"
        )
    valid = valid_mask(gt)
    truth = np.where(valid, gt, 0.0)
    errors = [
        np.where(valid, np.abs(np.asarray(p, np.float64) - truth), 0.0) for p in (base, candidate)
    ]
    counts = _tile_sums(valid.astype(np.float64), tile)
    keep = counts > 0
    if not keep.any():
        raise ValueError("the ground truth has no valid pixel to compare the predictions on")
    sums = [
        _tile_sums(errors[1] - errors[0], tile),
        100.0 * _tile_sums((errors[1] > 3.0).astype(np.float64) - (errors[0] > 3.0), tile),
    ]
    counts, sums = counts[keep], [s[keep] for s in sums]
    weights = np.random.default_rng(seed).multinomial(
        counts.size, np.full(counts.size, 1.0 / counts.size), size=draws
    )
    tail = 50.0 * (1.0 - level)
    result = []
    for metric, tile_sums in zip(("EPE", "bad-3"), sums):
        resampled = (weights @ tile_sums) / (weights @ counts)
        low, high = np.percentile(resampled, [tail, 100.0 - tail])
        result.append(
            Difference(
                metric, float(tile_sums.sum() / counts.sum()), float(low), float(high), level
            )
        )
    return result[0], result[1]
