# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo settings``: a copy of a weights file with other run-time settings.

The settings are the config fields that say how the predictor runs the network
(``RUN_TIME_SETTINGS``: the default ``inference_scale``, the ``step_median`` radius); the learned
tensors are copied unchanged. This is how the shipped file got its step median, and how a
user's own weights (``edgestereo adapt``'s, or those of an earlier version) get one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..model.weights import WeightsError, with_settings

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("weights", type=Path, help="weights file to copy (.safetensors)")
    parser.add_argument("out", type=Path, help="weights file to write (.safetensors)")
    parser.add_argument(
        "--step-median",
        type=int,
        metavar="PX",
        help="radius of the image-guided weighted median at disparity steps; 0 = none",
    )
    parser.add_argument(
        "--inference-scale", type=float, metavar="S", help="default network input size / image size"
    )


def run(args: argparse.Namespace) -> int:
    settings = {
        name: value
        for name, value in (
            ("step_median", args.step_median),
            ("inference_scale", args.inference_scale),
        )
        if value is not None
    }
    if not settings:
        print(
            "edgestereo settings: error: give --step-median or --inference-scale", file=sys.stderr
        )
        return 2
    try:
        path = with_settings(args.weights, args.out, **settings)
    except (WeightsError, ValueError) as exc:
        print(f"edgestereo settings: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({', '.join(f'{k} {v}' for k, v in settings.items())})")
    return 0
