# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Training checkpoints: model, optimiser, step and config, resumable."""

from __future__ import annotations

from pathlib import Path

import torch

from ..model.config import EdgeStereoConfig

__all__ = ["save_checkpoint", "load_checkpoint", "latest_checkpoint"]


def save_checkpoint(
    path: Path,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    step: int,
    phase: int,
    extra: dict | None = None,
) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "step": step,
        "phase": phase,
        "config": model.config.to_dict(),
        "extra": extra or {},
    }
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)
    return path


def load_checkpoint(path: Path) -> dict:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad file; name the file either way
        raise RuntimeError(f"checkpoint {path} cannot be read: {exc}") from exc
    for key in ("model", "optimizer", "step", "phase", "config"):
        if key not in state:
            raise RuntimeError(
                f"checkpoint {path} lacks '{key}': not an edgestereo training checkpoint"
            )
    state["config"] = EdgeStereoConfig.from_dict(state["config"])
    return state


def latest_checkpoint(out_dir: Path, phase: int) -> Path | None:
    path = out_dir / f"phase{phase}_last.pt"
    return path if path.is_file() else None
