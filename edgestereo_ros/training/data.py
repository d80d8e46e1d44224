# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Training data: endless synthetic scenes or a real dataset, as tensors for a DataLoader."""

from __future__ import annotations

import dataclasses

import torch

from ..data.loaders import TorchDataset, open_dataset
from ..data.splits import scenes_v2
from ..data.synthetic import SceneSettings, SyntheticStereo

__all__ = ["synthetic_pairs", "training_pairs", "Alternating", "RANGE_SCOPES"]

# which synthetic scenes a training range applies to: all, or data v2 alone
RANGE_SCOPES = ("all", "v2")


class Alternating(torch.utils.data.Dataset):
    """The items of several datasets in turn: item i is item i // n of dataset i % n, so every
    batch of n or more mixes them evenly."""

    def __init__(self, datasets: list) -> None:
        self.datasets = datasets

    def __len__(self) -> int:
        return min(len(d) for d in self.datasets) * len(self.datasets)

    def __getitem__(self, index: int) -> dict:
        n = len(self.datasets)
        return self.datasets[index % n][index // n]


def synthetic_pairs(
    seed: int,
    crop: tuple[int, int],
    length: int = 10_000_000,
    max_disparity: tuple[float, float] | None = None,
    range_prior: str = "uniform",
) -> TorchDataset:
    """Synthetic scenes rendered straight at the crop size; ``max_disparity``: the range each
    scene's largest disparity is drawn from (None: the generator's own), with ``range_prior``."""
    settings = SceneSettings(height=crop[0], width=crop[1])
    settings = _with_range(settings, max_disparity, range_prior)
    return TorchDataset(SyntheticStereo(seed=seed, length=length, settings=settings))


def _with_range(
    settings: SceneSettings, max_disparity: tuple[float, float] | None, range_prior: str
) -> SceneSettings:
    return dataclasses.replace(
        settings,
        max_disparity=max_disparity or settings.max_disparity,
        range_prior=range_prior,
    )


def training_pairs(
    spec: str,
    seed: int,
    crop: tuple[int, int],
    photo_dir: str | None = None,
    max_disparity: tuple[float, float] | None = None,
    range_prior: str = "uniform",
    range_scope: str = "all",
) -> TorchDataset:
    """``synthetic`` (the original scenes), ``synthetic-v2`` (data/splits.py, with the photos of
    ``photo_dir`` beside the bundled ones), ``synthetic-mix`` (the two in turn) or ``KIND:ROOT``
    (a real dataset in its published layout, randomly cropped). ``max_disparity`` sets the
    synthetic scenes' range of largest disparities and ``range_prior`` how it is drawn, as
    ``synthetic_pairs``; ``range_scope`` ``v2`` sets them for data v2 alone, so the original
    scenes of ``synthetic-mix`` keep their own range."""
    if range_scope not in RANGE_SCOPES:
        raise ValueError(f"range scope {range_scope!r}: expected one of {RANGE_SCOPES}")

    def original() -> TorchDataset:
        if range_scope == "v2":
            return synthetic_pairs(seed, crop)
        return synthetic_pairs(seed, crop, max_disparity=max_disparity, range_prior=range_prior)

    if spec == "synthetic":
        return original()
    settings = _with_range(scenes_v2(crop[0], crop[1], photo_dir), max_disparity, range_prior)
    v2 = TorchDataset(SyntheticStereo(seed=seed, length=10_000_000, settings=settings))
    if spec == "synthetic-v2":
        return v2
    if spec == "synthetic-mix":
        return Alternating([original(), v2])
    return TorchDataset(open_dataset(spec), crop_size=crop)
