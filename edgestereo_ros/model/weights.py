# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Weights files: safetensors tensors with the architecture config stored beside them."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from .config import EdgeStereoConfig
from .edgestereo import EdgeStereo

__all__ = [
    "WeightsError",
    "save_weights",
    "load_weights",
    "read_config",
    "with_settings",
    "RUN_TIME_SETTINGS",
]

CONFIG_KEY = "edgestereo_config"
# config fields that say how the predictor runs the network, not what the tensors hold
RUN_TIME_SETTINGS = ("inference_scale", "step_median")


class WeightsError(RuntimeError):
    """A weights file is missing, unreadable or does not match its network."""


def save_weights(model: EdgeStereo, path: str | Path, metadata: dict | None = None) -> Path:
    """Write ``model``'s state dict and config (and string ``metadata``) to a safetensors file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    meta = {CONFIG_KEY: json.dumps(model.config.to_dict())}
    meta.update({k: str(v) for k, v in (metadata or {}).items()})
    save_file(tensors, str(path), metadata=meta)
    return path


def _read(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    if not path.is_file():
        raise WeightsError(f"weights file {path} does not exist")
    try:
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as handle:
            meta = handle.metadata() or {}
        tensors = load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise WeightsError(
            f"weights file {path} is not a readable safetensors file: {exc}"
        ) from exc
    if CONFIG_KEY not in meta:
        raise WeightsError(
            f"weights file {path} has no '{CONFIG_KEY}' metadata: not an edgestereo_ros weights "
            "file"
        )
    return tensors, meta


def read_config(path: str | Path) -> tuple[EdgeStereoConfig, dict]:
    """The config and all metadata stored in a weights file."""
    path = Path(path)
    _, meta = _read(path)
    try:
        return EdgeStereoConfig.from_dict(json.loads(meta[CONFIG_KEY])), meta
    except (ValueError, TypeError) as exc:
        raise WeightsError(f"weights file {path}: stored config is invalid: {exc}") from exc


def load_weights(path: str | Path) -> tuple[EdgeStereo, dict]:
    """Rebuild the network from a weights file; errors name the file and what does not match."""
    path = Path(path)
    tensors, meta = _read(path)
    config, _ = read_config(path)
    model = EdgeStereo(config)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    wrong = [
        f"{k}: file {tuple(tensors[k].shape)} vs network {tuple(v.shape)}"
        for k, v in expected.items()
        if k in tensors and tensors[k].shape != v.shape
    ]
    if missing or unexpected or wrong:
        details = []
        if missing:
            details.append(f"missing {missing[:5]}{' ...' if len(missing) > 5 else ''}")
        if unexpected:
            details.append(f"unexpected {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}")
        if wrong:
            details.append(f"shape mismatch {wrong[:3]}")
        raise WeightsError(
            f"weights file {path} does not match its stored config ({config.preset}): "
            + "; ".join(details)
        )
    model.load_state_dict(tensors)
    return model, meta


def with_settings(path: str | Path, out: str | Path, **settings: float | int) -> Path:
    """Write ``path``'s tensors and metadata to ``out`` with new ``RUN_TIME_SETTINGS`` in its
    config; a ``settings`` entry in the metadata records them."""
    unknown = sorted(set(settings) - set(RUN_TIME_SETTINGS))
    if unknown or not settings:
        raise ValueError(f"expected some of the settings {RUN_TIME_SETTINGS}, got {unknown}")
    model, meta = load_weights(path)
    changed = EdgeStereo(model.config.replace(**settings))
    changed.load_state_dict(model.state_dict())
    said = ", ".join(f"{name} {value}" for name, value in sorted(settings.items()))
    kept = {k: v for k, v in meta.items() if k != CONFIG_KEY}
    return save_weights(changed, out, {**kept, "settings": said})
