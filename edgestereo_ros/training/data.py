"""Training data: endless synthetic scenes or a real dataset, as tensors for a DataLoader."""

from __future__ import annotations

from typing import Optional

from ..data.loaders import TorchDataset, open_dataset
from ..data.splits import scenes_v2
from ..data.synthetic import SceneSettings, SyntheticStereo

__all__ = ["synthetic_pairs", "training_pairs"]


def synthetic_pairs(seed: int, crop: tuple[int, int], length: int = 10_000_000) -> TorchDataset:
    """Synthetic scenes rendered straight at the crop size."""
    return TorchDataset(
        SyntheticStereo(
            seed=seed, length=length, settings=SceneSettings(height=crop[0], width=crop[1])
        )
    )


def training_pairs(
    spec: str, seed: int, crop: tuple[int, int], photo_dir: Optional[str] = None
) -> TorchDataset:
    """``synthetic`` (the original scenes), ``synthetic-v2`` (data/splits.py, with the photos of
    ``photo_dir`` beside the bundled ones) or ``KIND:ROOT`` (a real dataset in its published
    layout, randomly cropped)."""
    if spec == "synthetic":
        return synthetic_pairs(seed, crop)
    if spec == "synthetic-v2":
        settings = scenes_v2(crop[0], crop[1], photo_dir)
        return TorchDataset(SyntheticStereo(seed=seed, length=10_000_000, settings=settings))
    return TorchDataset(open_dataset(spec), crop_size=crop)
