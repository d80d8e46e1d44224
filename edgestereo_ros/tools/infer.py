# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo infer LEFT RIGHT --out DIR``: run the network on one rectified
pair and write its maps.

Writes, named after the left image: ``<stem>_disp.png`` (16-bit, disparity x 256, 0 = invalid:
the KITTI convention), ``<stem>_disp.pfm`` and ``<stem>_disp.npy`` (float32 px),
``<stem>_disp_color.png`` (TURBO with a labelled colour bar), ``<stem>_edge.png``, and the
per-pixel confidence in [0, 1] as ``<stem>_confidence.png`` (8-bit, 255 = 1) and
``<stem>_confidence.pfm`` (float32).
With a calibration (``--calib`` a Middlebury ``calib.txt``; the example's own), also
``<stem>_depth.pfm`` (float32 metres, inf where invalid, the Middlebury convention) and
``<stem>_points.ply`` (the coloured cloud, as the node's ``depth`` and ``points2``).
``--example motorcycle`` runs scikit-image's Middlebury Motorcycle pair with its ground truth.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from ..stereo.invalidation import invalid_pixels
from ..stereo.options import add_fusion_arguments, add_predictor_arguments, predictor_options
from ..stereo.pipeline import fuse_with_sgbm

__all__ = ["add_arguments", "run", "write_outputs", "write_3d"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("left", type=Path, nargs="?", metavar="LEFT", help="rectified left image")
    parser.add_argument(
        "right", type=Path, nargs="?", metavar="RIGHT", help="rectified right image"
    )
    parser.add_argument(
        "--example",
        choices=("motorcycle",),
        help="use a bundled pair (and its ground truth) instead of LEFT RIGHT",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    # one pair: tracing a graph would cost more than it saves
    add_predictor_arguments(parser, workers=False, default_backend="eager")
    parser.add_argument(
        "--gt",
        type=Path,
        metavar="FILE",
        help="ground-truth disparity (.pfm, KITTI 16-bit .png or .npy) to score against",
    )
    parser.add_argument(
        "--calib",
        type=Path,
        metavar="FILE",
        help="Middlebury 2014 calib.txt: also write depth (.pfm, metres) and the point cloud "
        "(.ply)",
    )
    parser.add_argument(
        "--max-disparity-spread",
        type=float,
        default=0.0,
        metavar="PX",
        help="in depth and the cloud, leave out pixels whose disparity spans more than PX in "
        "their 5x5 neighbourhood (default 0: none)",
    )
    parser.add_argument(
        "--min-confidence",
        type=float,
        default=0.0,
        metavar="C",
        help="in depth and the cloud, leave out pixels whose confidence lies below C, in [0, 1] "
        "(default 0: none)",
    )
    add_fusion_arguments(parser)
    parser.add_argument(
        "--vmin",
        type=float,
        metavar="D",
        help="disparity at the bottom of the colour bar (default: 1st percentile)",
    )
    parser.add_argument(
        "--vmax",
        type=float,
        metavar="D",
        help="disparity at the top of the colour bar (default: 99th percentile)",
    )


def _imwrite(path: Path, image: np.ndarray) -> Path:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"cannot write image file {path}")
    return path


def write_outputs(
    out_dir: Path,
    stem: str,
    disp: np.ndarray,
    edge: np.ndarray | None,
    vmin: float | None = None,
    vmax: float | None = None,
    confidence: np.ndarray | None = None,
) -> list[Path]:
    """Write the disparity (16-bit PNG, PFM, NPY, colorized PNG), the edge PNG and the
    confidence (8-bit PNG, PFM); returns the paths."""
    from ..data.loaders import write_kitti_disparity
    from ..data.pfm import write_pfm
    from .visualize import colorize_disparity, edge_to_png, probability_to_png

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        write_kitti_disparity(out_dir / f"{stem}_disp.png", disp),
        write_pfm(out_dir / f"{stem}_disp.pfm", disp),
    ]
    np.save(out_dir / f"{stem}_disp.npy", disp.astype(np.float32))
    paths.append(out_dir / f"{stem}_disp.npy")
    paths.append(
        _imwrite(
            out_dir / f"{stem}_disp_color.png",
            cv2.cvtColor(colorize_disparity(disp, vmin, vmax), cv2.COLOR_RGB2BGR),
        )
    )
    if edge is not None:
        paths.append(_imwrite(out_dir / f"{stem}_edge.png", edge_to_png(edge)))
    if confidence is not None:
        paths += [
            _imwrite(
                out_dir / f"{stem}_confidence.png", probability_to_png(confidence, "confidence")
            ),
            write_pfm(out_dir / f"{stem}_confidence.pfm", confidence),
        ]
    return paths


def write_3d(
    out_dir: Path,
    stem: str,
    disp: np.ndarray,
    left: np.ndarray,
    calib,
    invalid: np.ndarray | None,
) -> list[Path]:
    """Depth (PFM, metres, inf where ``invalid``) and the coloured cloud (PLY, without the
    ``invalid`` pixels) of ``disp`` under a Middlebury ``calib``."""
    from ..data.pfm import write_pfm
    from ..stereo.reprojection import middlebury_camera, reproject, write_ply

    if (calib.height, calib.width) != disp.shape:
        raise ValueError(
            f"the calibration is for {calib.width}x{calib.height} images, the pair is "
            f"{disp.shape[1]}x{disp.shape[0]}"
        )
    points = reproject(disp, middlebury_camera(calib), invalid)
    paths = [write_pfm(out_dir / f"{stem}_depth.pfm", np.nan_to_num(points[..., 2], nan=np.inf))]
    write_ply(out_dir / f"{stem}_points.ply", points, left)
    return paths + [out_dir / f"{stem}_points.ply"]


def run(args: argparse.Namespace) -> int:
    from ..data.loaders import (
        MOTORCYCLE_CALIB,
        DatasetError,
        motorcycle,
        read_disparity,
        read_middlebury_calib,
        read_rgb,
    )
    from ..evaluation.metrics import disparity_metrics
    from ..model import WeightsError

    def fail(message: str) -> int:
        print(f"edgestereo infer: error: {message}", file=sys.stderr)
        return 2

    if args.example and (args.left or args.right):
        return fail("give either LEFT RIGHT or --example, not both")
    if not args.example and not (args.left and args.right):
        return fail("expected LEFT and RIGHT image paths (or --example motorcycle)")
    if args.max_disparity_spread < 0:
        return fail(f"--max-disparity-spread must be >= 0 px, got {args.max_disparity_spread}")
    if not 0.0 <= args.min_confidence <= 1.0:
        return fail(f"--min-confidence must lie in [0, 1], got {args.min_confidence}")
    try:
        if args.example:
            sample = motorcycle()
            left, right, gt, stem = (
                sample["left"],
                sample["right"],
                sample["disparity"],
                "motorcycle",
            )
            calib = MOTORCYCLE_CALIB
        else:
            left, right, gt, stem = read_rgb(args.left), read_rgb(args.right), None, args.left.stem
            calib = None
        if args.calib is not None:
            calib = read_middlebury_calib(args.calib)
        if args.gt is not None:
            gt = read_disparity(args.gt)
        if left.shape != right.shape:
            return fail(
                f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} vs "
                f"{right.shape[1]}x{right.shape[0]}"
            )
        if gt is not None and gt.shape != left.shape[:2]:
            return fail(
                f"ground truth {args.gt} is {gt.shape[1]}x{gt.shape[0]}; expected the image size "
                f"{left.shape[1]}x{left.shape[0]}"
            )
        predictor = predictor_options(args).load()
        start = time.perf_counter()
        disp, edge, confidence = predictor.predict(left, right, confidence=True)
        if args.sgbm_fusion:
            disp = fuse_with_sgbm(predictor, disp, left, right, args.sgbm_num_disparities)
        elapsed_ms = 1000.0 * (time.perf_counter() - start)
        paths = write_outputs(args.out, stem, disp, edge, args.vmin, args.vmax, confidence)
        if calib is not None:
            invalid = invalid_pixels(
                disp, args.max_disparity_spread, confidence, args.min_confidence
            )
            paths += write_3d(args.out, stem, disp, left, calib, invalid)
    except (DatasetError, WeightsError, ValueError, OSError) as exc:
        return fail(str(exc))
    h, w = left.shape[:2]
    ih, iw = predictor.inference_size(h, w)
    fusion = " + SGBM fusion" if args.sgbm_fusion else ""
    print(
        f"EdgeStereo {predictor.name}{fusion}: {w}x{h} pair (network at {iw}x{ih}) in "
        f"{elapsed_ms:.1f} ms"
        f"; step median {predictor.step_median_state}"
        f"; confidence source: {predictor.confidence_source}"
    )
    if gt is not None:
        m = disparity_metrics(disp, gt)
        print(
            f"accuracy: EPE {m.epe:.3f} px, bad-1 {m.bad1:.2f} %, bad-2 {m.bad2:.2f} %, bad-3 "
            f"{m.bad3:.2f} %, D1 {m.d1:.2f} % over {m.valid_pixels} valid pixels"
        )
    for path in paths:
        print(f"wrote {path}")
    return 0
