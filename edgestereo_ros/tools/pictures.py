# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Rows of titled panels, one row per stereo pair: what the picture scripts of ``bench/`` share
(their pairs from ``--example motorcycle`` and ``--pair LEFT RIGHT``, the picture they write)."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from ..data.loaders import motorcycle, read_rgb
from .visualize import titled

__all__ = ["PANEL_WIDTH", "panel", "add_pair_arguments", "named_pairs", "write_rows"]

PANEL_WIDTH = 320


def panel(image: np.ndarray, title: str) -> np.ndarray:
    """An RGB panel scaled to ``PANEL_WIDTH`` px wide, titled."""
    height = round(image.shape[0] * PANEL_WIDTH / image.shape[1])
    return titled(cv2.resize(image, (PANEL_WIDTH, height), interpolation=cv2.INTER_AREA), title)


def add_pair_arguments(parser: argparse.ArgumentParser, weights: bool = True) -> None:
    """``--example motorcycle``, ``--pair LEFT RIGHT`` (repeatable), ``--weights`` (unless
    ``weights`` is false: a script that takes several), ``--out``."""
    parser.add_argument("--example", choices=["motorcycle"], action="append", default=[])
    parser.add_argument("--pair", nargs=2, type=Path, action="append", default=[])
    if weights:
        parser.add_argument("--weights", type=Path, help="weights (default: the shipped ones)")
    parser.add_argument("--out", type=Path, required=True, help="picture to write (.png or .jpg)")


def named_pairs(args: argparse.Namespace) -> list[tuple[str, np.ndarray, np.ndarray, object]]:
    """(name, left, right, ground truth or None) of every pair asked for; Motorcycle (with its
    ground truth) when none is."""
    pairs: list[tuple[str, np.ndarray, np.ndarray, object]] = []
    if args.example or not args.pair:
        sample = motorcycle()
        pairs.append(("motorcycle", sample["left"], sample["right"], sample["disparity"]))
    for left, right in args.pair:
        pairs.append((left.stem, read_rgb(left), read_rgb(right), None))
    return pairs


def write_rows(rows: list[np.ndarray], out: Path) -> None:
    """Stack the RGB rows (one width) into one picture at ``out`` (JPEG quality 85)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    grid = np.concatenate(rows, axis=0)
    cv2.imwrite(str(out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"wrote {out}")
