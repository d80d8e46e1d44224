# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo adapt``: adapt the network to your camera from unlabeled pairs or a rosbag.

Thin over ``adaptation.py``: it reads the pairs (image files, the bundled example, or a bag's
synchronized image topics), holds out the last ``--holdout`` share of them, adapts, and writes
an ordinary weights file with a JSON report beside it (``OUT`` with ``.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch
from tqdm import tqdm

from ..model import WeightsError, load_weights, save_weights
from ..model.predictor import DEFAULT_WEIGHTS, shipped_or_path
from .adaptation import (
    AdaptError,
    AdaptPair,
    AdaptSettings,
    adapt,
    pair_scores,
    prepare_pairs,
    settings_metadata,
)

if TYPE_CHECKING:  # tools.bag needs ROS; the --pair path runs without it
    from ..tools.bag import BagTopics

__all__ = ["add_arguments", "run", "read_pairs", "bag_pairs", "split_holdout", "REPORT_ROWS"]

DEFAULT_MAX_PAIRS = 200
REPORT_ROWS = (
    ("sgbm_epe", "EPE vs confident SGBM (px)"),
    ("sgbm_bad1", "bad-1 vs confident SGBM (%)"),
    ("photometric", "photometric error"),
    ("gt_epe", "EPE (px)"),
    ("gt_bad1", "bad-1 (%)"),
    ("gt_bad3", "bad-3 (%)"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "out", type=Path, metavar="OUT.safetensors", help="adapted weights to write"
    )
    source = parser.add_argument_group("pairs (one source)")
    source.add_argument(
        "--pair",
        nargs=2,
        action="append",
        type=Path,
        metavar=("LEFT", "RIGHT"),
        help="a rectified pair of image files; repeatable",
    )
    source.add_argument(
        "--gt",
        action="append",
        type=Path,
        metavar="FILE",
        help="ground truth of each --pair in order (.pfm, KITTI .png, .npy), for the report only",
    )
    source.add_argument(
        "--example",
        choices=("motorcycle",),
        help="the bundled pair (its ground truth for the report only)",
    )
    source.add_argument("--bag", type=Path, help="rosbag2 directory or file (sqlite3 or mcap)")
    source.add_argument(
        "--left", help="left image topic of --bag: sensor_msgs/Image or CompressedImage"
    )
    source.add_argument("--right", help="right image topic of --bag")
    source.add_argument("--left-info", help="left camera_info topic (needed with --rectify)")
    source.add_argument("--right-info", help="right camera_info topic (needed with --rectify)")
    source.add_argument(
        "--rectify", action="store_true", help="the bag's images are image_raw: rectify them first"
    )
    source.add_argument(
        "--approximate-sync",
        type=float,
        metavar="SECONDS",
        help="pair by nearest stamp within SECONDS",
    )
    source.add_argument(
        "--max-pairs",
        type=int,
        default=DEFAULT_MAX_PAIRS,
        help=f"pairs taken from --bag, evenly spaced over it (default {DEFAULT_MAX_PAIRS})",
    )
    parser.add_argument(
        "--weights",
        type=Path,
        metavar="BASE",
        help="starting weights, 'fast' or 'quarter' (shipped files by name); default: the shipped "
        "ones",
    )
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument(
        "--minutes",
        type=float,
        default=AdaptSettings.minutes,
        help=f"wall-time budget of the adaptation (default {AdaptSettings.minutes:g})",
    )
    budget.add_argument(
        "--iterations", type=int, help="a fixed number of iterations instead of --minutes"
    )
    parser.add_argument(
        "--holdout",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="share of the pairs (the last ones) left out of the adaptation for the report; "
        "0 (default): report on the adaptation pairs",
    )
    parser.add_argument("--lr", type=float, default=AdaptSettings.lr)
    parser.add_argument(
        "--num-disparities",
        type=int,
        metavar="N",
        help="StereoSGBM's range for the proxy labels, a multiple of 16; default: one "
        "covering the base network's output",
    )
    parser.add_argument(
        "--replay-every",
        type=int,
        default=AdaptSettings.replay_every,
        metavar="N",
        help="every N-th iteration rehearses a labeled synthetic scene, so that the network does "
        f"not forget (default {AdaptSettings.replay_every}; 0: never)",
    )
    parser.add_argument("--seed", type=int, default=AdaptSettings.seed)
    parser.add_argument(
        "--threads", type=int, help="torch and OpenCV threads (default: the libraries' own)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def read_pairs(paths: list[tuple[Path, Path]], gts: list[Path] | None) -> list[AdaptPair]:
    """Image-file pairs, each with its ground truth where ``gts`` gives one per pair."""
    from ..data.loaders import read_disparity, read_rgb

    if gts and len(gts) != len(paths):
        raise AdaptError(
            f"--gt given {len(gts)} times for {len(paths)} --pair: give one per pair, in order"
        )
    return [
        AdaptPair(
            read_rgb(left), read_rgb(right), left.stem, read_disparity(gts[i]) if gts else None
        )
        for i, (left, right) in enumerate(paths)
    ]


def _rgb(image: np.ndarray) -> np.ndarray:
    """A decoded bag image (mono, RGB, uint16 or float) as H x W x 3 uint8."""
    if image.dtype != np.uint8:
        scale = 255.0 / 65535.0 if image.dtype == np.uint16 else 255.0
        image = np.clip(image.astype(np.float32) * scale + 0.5, 0, 255).astype(np.uint8)
    return np.repeat(image[..., None], 3, axis=2) if image.ndim == 2 else image


def bag_pairs(
    bag: Path,
    topics: BagTopics,
    *,
    max_pairs: int,
    rectify: bool = False,
    approximate_sync: float | None = None,
    progress: bool = True,
) -> list[AdaptPair]:
    """Up to ``max_pairs`` synchronized pairs of ``bag``, evenly spaced over the recording."""
    if max_pairs < 1:
        raise AdaptError(f"--max-pairs must be >= 1, got {max_pairs}")
    from rosbags.rosbag2 import Reader, ReaderError

    from ..tools.bag import BagError, PairReader

    if not (topics.left and topics.right):
        raise AdaptError("--bag needs --left and --right image topics")
    if rectify and not (topics.left_info and topics.right_info):
        raise AdaptError(
            "--rectify needs --left-info and --right-info: "
            "each image is rectified with its camera_info"
        )
    try:
        with Reader(bag) as reader:
            pairs = PairReader(
                reader,
                topics,
                rectify=rectify,
                approximate_sync=approximate_sync,
                progress=progress,
            )
            frames = sum(c.msgcount for c in reader.connections if c.topic == topics.left)
            stride = max(1, math.ceil(frames / max_pairs))  # only the kept pairs in memory
            found = [
                AdaptPair(
                    _rgb(p.left),
                    _rgb(p.right),
                    f"{p.header.stamp.sec}.{p.header.stamp.nanosec:09d}",
                )
                for i, p in enumerate(pairs)
                if i % stride == 0
            ]
    except (BagError, ReaderError) as exc:
        raise AdaptError(f"--bag {bag}: {exc}") from None
    if not found:
        raise AdaptError(
            f"no stereo pair matched between {topics.left} and {topics.right} in {bag} "
            f"({pairs.sync.unmatched} unmatched frames, {pairs.rejected} rejected); "
            "try --approximate-sync"
        )
    return found


def split_holdout(
    pairs: list[AdaptPair], fraction: float
) -> tuple[list[AdaptPair], list[AdaptPair]]:
    """(adaptation pairs, held-out pairs): the last ``fraction`` of them, in recording order, so
    that no held-out frame sits between two adaptation frames."""
    if not 0.0 <= fraction < 1.0:
        raise AdaptError(f"--holdout must lie in [0, 1), got {fraction}")
    count = max(1, round(fraction * len(pairs))) if fraction > 0 else 0
    if count >= len(pairs):
        raise AdaptError(f"--holdout {fraction} leaves no pair of {len(pairs)} to adapt on")
    return pairs[: len(pairs) - count], pairs[len(pairs) - count :]


def _source(args: argparse.Namespace) -> tuple[list[AdaptPair], str]:
    given = [
        name
        for name, on in (("--pair", args.pair), ("--example", args.example), ("--bag", args.bag))
        if on
    ]
    if len(given) != 1:
        raise AdaptError(
            "give exactly one source of pairs: --pair, --example or --bag "
            f"(got {', '.join(given) or 'none'})"
        )
    if args.gt and not args.pair:
        raise AdaptError("--gt goes with --pair")
    if args.pair:
        return read_pairs(args.pair, args.gt), f"{len(args.pair)} image pairs"
    if args.example:
        from ..data.loaders import motorcycle

        sample = motorcycle()
        return [
            AdaptPair(sample["left"], sample["right"], "motorcycle", sample["disparity"])
        ], "example motorcycle"
    from ..tools.bag import BagTopics

    pairs = bag_pairs(
        args.bag,
        BagTopics(args.left, args.right, args.left_info, args.right_info),
        max_pairs=args.max_pairs,
        rectify=args.rectify,
        approximate_sync=args.approximate_sync,
        progress=not args.quiet,
    )
    return pairs, f"bag {args.bag.name} ({args.left}, {args.right})"


def _table(before: dict, after: dict) -> str:
    lines = ["| score | before | after |", "|---|---:|---:|"]
    for key, label in REPORT_ROWS:
        if key in before:
            lines.append(f"| {label} | {before[key]:.3f} | {after[key]:.3f} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..data.loaders import DatasetError

    try:
        if args.threads:
            torch.set_num_threads(args.threads)
            cv2.setNumThreads(args.threads)
        if args.out.suffix != ".safetensors":
            raise AdaptError(f"OUT {args.out}: expected a .safetensors file name")
        pairs, source = _source(args)
        train_pairs, held_out = split_holdout(pairs, args.holdout)
        base_path = shipped_or_path(args.weights) if args.weights else DEFAULT_WEIGHTS
        base_name = str(args.weights) if args.weights else f"{DEFAULT_WEIGHTS.name} (shipped)"
        model, _ = load_weights(base_path)
        settings = AdaptSettings(
            minutes=args.minutes,
            iterations=args.iterations,
            lr=args.lr,
            seed=args.seed,
            replay_every=args.replay_every,
            num_disparities=args.num_disparities,
        )
        prepared, span = prepare_pairs(model, pairs, settings.num_disparities)
        train_prepared = prepared[: len(train_pairs)]
        report_prepared = prepared[len(train_pairs) :] or train_prepared
        bar = tqdm(
            total=100,
            disable=args.quiet,
            desc="adapt",
            bar_format="{l_bar}{bar}| {postfix}",
            dynamic_ncols=True,
            file=sys.stderr,
        )

        def on_step(step: int, done: float, losses: dict[str, float]) -> None:
            bar.n = min(100, int(100 * done))
            bar.set_postfix(
                {"it": step, **{k: f"{v:.3f}" for k, v in losses.items()}}, refresh=False
            )
            bar.refresh()

        result = adapt(model, train_prepared, settings, on_step)
        bar.close()
    except (AdaptError, DatasetError, WeightsError, OSError) as exc:
        print(f"edgestereo adapt: error: {exc}", file=sys.stderr)
        return 2
    from ..model import StereoPredictor

    predictor = StereoPredictor(result.model)
    before = pair_scores(report_prepared, [p.base for p in report_prepared])
    after = pair_scores(
        report_prepared, [predictor.predict(p.pair.left, p.pair.right)[0] for p in report_prepared]
    )
    metadata = {
        "adapted_from": base_name,
        "adapt_data": source,
        "adapt_iterations": result.iterations,
        "adapt_seconds": f"{result.seconds:.0f}",
        "adapt_sgbm_num_disparities": span,
        "adapt_pairs": ", ".join(p.name for p in train_pairs),
        **settings_metadata(settings),
    }
    save_weights(result.model, args.out, metadata=metadata)
    report = {
        "weights": str(args.out),
        "base": base_name,
        "data": source,
        "iterations": result.iterations,
        "seconds": result.seconds,
        "sgbm_num_disparities": span,
        "held_out": bool(held_out),
        "adaptation_pairs": [p.name for p in train_pairs],
        "report_pairs": [p.pair.name for p in report_prepared],
        "final_losses": result.losses,
        "before": before,
        "after": after,
    }
    report_path = args.out.with_suffix(".json")
    report_path.write_text(json.dumps(report, indent=2))
    which = "held-out" if held_out else "adaptation (no --holdout: not held out)"
    print(
        f"adapted on {len(train_pairs)} pair(s) for {result.iterations} iterations "
        f"in {result.seconds:.0f} s; scored on the {len(report_prepared)} {which} pair(s):\n"
        f"{_table(before, after)}"
    )
    print(f"wrote {args.out} and {report_path}")
    return 0
