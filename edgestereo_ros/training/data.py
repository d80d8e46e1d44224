"""Training batches: numpy scenes (synthetic or real datasets) to tensors."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from ..data.synthetic import SceneSettings, SyntheticStereo

__all__ = ["TensorPairs", "synthetic_pairs", "to_tensors"]


def to_tensors(sample: dict) -> dict[str, torch.Tensor]:
    """uint8 H x W x 3 images -> [3, H, W] float in [0, 1]; maps -> [1, H, W] float32."""
    out = {
        "left": torch.from_numpy(np.ascontiguousarray(sample["left"])).permute(2, 0, 1).float().div_(255.0),
        "right": torch.from_numpy(np.ascontiguousarray(sample["right"])).permute(2, 0, 1).float().div_(255.0),
    }
    for key in ("disparity", "edge"):
        if sample.get(key) is not None:
            out[key] = torch.from_numpy(np.ascontiguousarray(sample[key], dtype=np.float32))[None]
    return out


class TensorPairs(Dataset):
    """Wraps a dataset of numpy sample dicts; random-crops to ``crop`` (H, W) when given."""

    def __init__(self, source, crop: tuple[int, int] | None = None, seed: int = 0) -> None:
        self.source, self.crop, self.seed = source, crop, seed

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        sample = self.source[index]
        if self.crop is not None:
            h, w = sample["left"].shape[:2]
            ch, cw = self.crop
            if h < ch or w < cw:
                raise ValueError(f"sample {index} is {h}x{w}, smaller than the crop {ch}x{cw}")
            rng = np.random.default_rng([self.seed, index])
            y, x = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
            sample = {k: (v[y:y + ch, x:x + cw] if isinstance(v, np.ndarray) else v) for k, v in sample.items()}
        return to_tensors(sample)


def synthetic_pairs(seed: int, crop: tuple[int, int], length: int = 10_000_000) -> TensorPairs:
    """Endless synthetic scenes rendered straight at the crop size."""
    return TensorPairs(SyntheticStereo(seed=seed, length=length, settings=SceneSettings(height=crop[0], width=crop[1])))
