# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo average``: the uniform mean of several weights files of one network (deviation).

Not in the paper (Sec. 3.5 trains each phase once). Runs fine-tuned from the same weights
with different seeds end in one basin of the loss, and the mean of their parameters often
scores better than each of them ("model soup", Wortsman et al., ICML 2022). A mean ships
by the same rule as every stage (docs/MODEL.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from ..model import load_weights, save_weights
from ..model.weights import CONFIG_KEY, WeightsError

__all__ = ["average_weights", "add_arguments", "run"]


def average_weights(paths: list[Path], out: Path) -> Path:
    """Write the mean of the float tensors of ``paths`` (one network config) to ``out``; metadata
    all inputs share is kept, and ``averaged`` lists the inputs' file names."""
    if len(paths) < 2:
        raise ValueError(f"averaging needs at least two weights files, got {len(paths)}")
    loaded = [load_weights(path) for path in paths]
    model, first_meta = loaded[0]
    for path, (other, _) in zip(paths[1:], loaded[1:]):
        if other.config != model.config:
            mine, theirs = model.config.to_dict(), other.config.to_dict()
            differs = sorted(k for k, v in mine.items() if theirs.get(k) != v)
            raise WeightsError(
                f"{path} holds another network than {paths[0]} (differs in {', '.join(differs)}): "
                "only one network's weights can be averaged"
            )
    states = [m.state_dict() for m, _ in loaded]
    mean = {
        name: torch.stack([s[name] for s in states]).mean(dim=0)
        if tensor.is_floating_point()
        else tensor
        for name, tensor in states[0].items()
    }
    model.load_state_dict(mean)
    shared = {
        k: v
        for k, v in first_meta.items()
        if k != CONFIG_KEY and all(meta.get(k) == v for _, meta in loaded[1:])
    }
    return save_weights(model, out, {**shared, "averaged": ", ".join(Path(p).name for p in paths)})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out", type=Path, help="weights file to write (.safetensors)")
    parser.add_argument(
        "weights", type=Path, nargs="+", help="two or more weights files of one network"
    )


def run(args: argparse.Namespace) -> int:
    try:
        path = average_weights(args.weights, args.out)
    except (WeightsError, ValueError) as exc:
        print(f"edgestereo average: error: {exc}", file=sys.stderr)
        return 2
    print(f"averaged {len(args.weights)} weights files: {path}")
    return 0
