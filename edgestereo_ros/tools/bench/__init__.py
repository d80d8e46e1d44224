# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench``: latency and throughput against StereoSGBM_3WAY, measured in one run.

Without ``--e2e`` it times ``StereoPredictor.predict`` (``predictor.py``); ``--e2e`` runs the
plain node in a child process over loopback DDS and reads its stage times from
``/diagnostics`` (``e2e.py``); ``--soak MINUTES`` runs it for minutes with malformed input
and an outage (``soak.py``). Every column is explained in bench/README.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_arguments", "run"]

EPILOG = (
    "The network flags are the node's parameters, as in 'edgestereo bag' and 'infer'. Without "
    "--e2e: --threads sets torch and OpenCV threads (default 2), --inference-scale the "
    "predictors' scale, and --backends replaces --backend; --workers and "
    "--no-camera-refinement are the node's (--e2e) only. --soak takes --weights and --threads."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ...stereo.backends import NODE_BACKENDS
    from ...stereo.options import add_predictor_arguments
    from . import e2e, predictor, soak

    parser.epilog = EPILOG
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="writes DIR/bench.md and DIR/bench.json (DIR/e2e.* with --e2e, DIR/soak.* with "
        "--soak)",
    )
    add_predictor_arguments(parser, backends=NODE_BACKENDS)
    predictor.add_arguments(parser)
    e2e.add_arguments(parser)
    soak.add_arguments(parser)


def _count_error(args: argparse.Namespace) -> str:
    """What is wrong with the run counts, '' when nothing is."""
    for name in ("repeats", "repeats_paper"):
        if getattr(args, name) < 1:
            return f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}"
    return ""


def _bench(args: argparse.Namespace) -> tuple[Path, Path]:
    """The selected bench's report, written; its paths, markdown first."""
    from .report import write_report

    if args.soak is not None:
        from .soak import soak, soak_markdown

        report = soak(args.soak, args.rate, args.e2e_size, args.weights or None, args.threads or 0)
        return write_report(args.out, "soak", report, soak_markdown(report))
    if args.e2e:
        from .e2e import e2e_bench
        from .e2e_markdown import e2e_markdown

        report = e2e_bench(args)
        return write_report(args.out, "e2e", report, e2e_markdown(report))
    from .predictor import predictor_bench, predictor_markdown

    report = predictor_bench(args)
    return write_report(args.out, "bench", report, predictor_markdown(report))


def run(args: argparse.Namespace) -> int:
    from ...model import WeightsError

    error = _count_error(args)
    if error:
        print(f"edgestereo bench: error: {error}", file=sys.stderr)
        return 2
    try:
        paths = _bench(args)
    except (ValueError, WeightsError, RuntimeError, OSError) as exc:
        print(f"edgestereo bench: error: {exc}", file=sys.stderr)
        return 2
    print(paths[0].read_text(encoding="utf-8"))
    print(f"wrote {paths[0]} and {paths[1]}")
    return 0
