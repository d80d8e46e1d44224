# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""How the network runs, said the same way by every tool and the node: one options type and one
set of command-line flags (``--weights``, ``--backend``, ``--inference-scale``,
``--no-camera-refinement``, ``--no-step-median``, ``--step-median-weighting``, ``--threads``,
``--workers``), and the
fusion's for the tools that run the node's pipeline (``--sgbm-fusion``,
``--sgbm-num-disparities``)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from ..model import StereoPredictor
from ..model.predictor import STEP_MEDIAN_WEIGHTINGS
from .backends import BACKENDS, NODE_BACKENDS, load_predictor
from .workers import MAX_AUTO_WORKERS, default_threads, default_workers

__all__ = [
    "PredictorOptions",
    "add_predictor_arguments",
    "predictor_options",
    "at_least_one",
    "disparity_count",
    "add_fusion_arguments",
]


@dataclass(frozen=True)
class PredictorOptions:
    """The node's weights, backend, inference_scale, camera_refinement, step_median,
    step_median_weighting, num_threads and inference_workers parameters; None and '' mean the
    node's 0 and ''."""

    weights: str = ""  # '' = the weights shipped in the package
    backend: str = NODE_BACKENDS[0]
    inference_scale: float | None = None  # None = the weights' own
    camera_refinement: bool = True
    step_median: bool = True
    step_median_weighting: str = STEP_MEDIAN_WEIGHTINGS[0]
    threads: int | None = None  # None = the usable cores shared among the workers
    workers: int | None = None  # None = one per usable core, at most MAX_AUTO_WORKERS
    parallel: bool = True  # False: one pair at a time (infer, eval), on torch's own threads

    @property
    def worker_count(self) -> int:
        return self.workers or default_workers()

    def load(self) -> StereoPredictor:
        """The predictor these options describe (WeightsError for a bad weights file)."""
        predictor = load_predictor(
            self.backend,
            self.weights or None,
            num_threads=self.threads
            or (default_threads(self.worker_count) if self.parallel else None),
            inference_scale=self.inference_scale,
        )
        predictor.refines_on_camera_grid = self.camera_refinement
        predictor.applies_step_median = self.step_median
        predictor.step_median_weighting = self.step_median_weighting
        return predictor


def at_least_one(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text}")
    return value


def disparity_count(text: str) -> int:
    """argparse type: SGBM's range for the fusion, 0 (from the network's output) or a positive
    multiple of 16."""
    value = int(text)
    if value < 0 or value % 16:
        raise argparse.ArgumentTypeError(f"expected 0 or a multiple of 16, got {text}")
    return value


def _scale(text: str) -> float:
    value = float(text)
    if not 0.1 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a value in [0.1, 1.0], got {text}")
    return value


def add_predictor_arguments(
    parser: argparse.ArgumentParser,
    *,
    workers: bool = True,
    backends: tuple[str, ...] = NODE_BACKENDS,
    default_backend: str = NODE_BACKENDS[0],
) -> None:
    """The predictor flags, as the node's parameters; ``workers`` False for a tool that runs one
    pair at a time."""
    group = parser.add_argument_group("network (as the node's parameters)")
    group.add_argument(
        "--weights",
        default="",
        help="weights file, 'fast' (the shipped network in stage S's time) or 'quarter' (the "
        "shipped network matching on 1/4 of the camera); default: the weights shipped in the "
        "package",
    )
    group.add_argument(
        "--backend",
        choices=backends,
        default=default_backend,
        help="how torch runs the network: "
        + "; ".join(f"{name} = {BACKENDS[name].description}" for name in backends)
        + f" (default {default_backend})",
    )
    group.add_argument(
        "--inference-scale",
        type=_scale,
        help="network input size / image size, 0.1..1.0; default: the weights' own",
    )
    group.add_argument(
        "--no-camera-refinement",
        action="store_true",
        help="skip the weights' camera refinement (the network's estimate upsampled)",
    )
    group.add_argument(
        "--no-step-median",
        action="store_true",
        help="skip the weights' image-guided weighted median at disparity steps",
    )
    group.add_argument(
        "--step-median-weighting",
        choices=STEP_MEDIAN_WEIGHTINGS,
        default=STEP_MEDIAN_WEIGHTINGS[0],
        help="what weighs the step median's samples: colour (default) or confidence (colour "
        "times the weights' confidence head, computed on every pair: slower)",
    )
    group.add_argument(
        "--threads",
        type=at_least_one,
        help="torch threads of each worker; default: the usable cores shared among the workers"
        if workers
        else "torch threads; default: torch's own",
    )
    if workers:
        group.add_argument(
            "--workers",
            type=at_least_one,
            help="pairs run side by side, one thread each; default: one per usable core, at most "
            f"{MAX_AUTO_WORKERS}",
        )


def add_fusion_arguments(parser: argparse.ArgumentParser) -> None:
    """``--sgbm-fusion`` and ``--sgbm-num-disparities``, as the node's sgbm_* parameters."""
    parser.add_argument(
        "--sgbm-fusion",
        action="store_true",
        help="replace the network's disparity with SGBM's where SGBM is confident and the images "
        "support it, as the node's sgbm_fusion",
    )
    parser.add_argument(
        "--sgbm-num-disparities",
        type=disparity_count,
        default=0,
        metavar="N",
        help="SGBM's range for --sgbm-fusion, a multiple of 16 (default 0: from the network's "
        "output)",
    )


def predictor_options(args: argparse.Namespace) -> PredictorOptions:
    """The PredictorOptions of parsed ``add_predictor_arguments`` flags."""
    return PredictorOptions(
        weights=str(args.weights or ""),
        backend=args.backend,
        inference_scale=args.inference_scale,
        camera_refinement=not args.no_camera_refinement,
        step_median=not args.no_step_median,
        step_median_weighting=args.step_median_weighting,
        threads=args.threads,
        workers=getattr(args, "workers", None),
        parallel=hasattr(args, "workers"),
    )
