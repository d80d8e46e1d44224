"""Training data: endless synthetic scenes or a real dataset, as tensors for a DataLoader."""

from __future__ import annotations

from ..data.loaders import TorchDataset, open_dataset
from ..data.synthetic import SceneSettings, SyntheticStereo

__all__ = ["synthetic_pairs", "training_pairs"]


def synthetic_pairs(seed: int, crop: tuple[int, int], length: int = 10_000_000) -> TorchDataset:
    """Synthetic scenes rendered straight at the crop size."""
    return TorchDataset(
        SyntheticStereo(
            seed=seed, length=length, settings=SceneSettings(height=crop[0], width=crop[1])
        )
    )


def training_pairs(spec: str, seed: int, crop: tuple[int, int]) -> TorchDataset:
    """``synthetic`` or ``KIND:ROOT`` (a real dataset in its published layout, randomly cropped)."""
    if spec == "synthetic":
        return synthetic_pairs(seed, crop)
    return TorchDataset(open_dataset(spec), crop_size=crop)
