# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo`` command line: infer | eval | select | train | adapt | bag | bench | average |
prune | settings | photos.

Each subcommand lives in its own module, which provides ``add_arguments(parser)`` and
``run(args) -> int``; this file only wires them together.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..stereo.allocator import retain_freed_memory

__all__ = ["main"]

SUBCOMMANDS = {
    "infer": ("edgestereo_ros.tools.infer", "run the network on one rectified pair and write maps"),
    "eval": (
        "edgestereo_ros.evaluation.evaluate",
        "accuracy against ground truth, side by side with StereoSGBM",
    ),
    "select": (
        "edgestereo_ros.evaluation.selection",
        "whether candidate weights may replace the default: Motorcycle, held-out and hard splits",
    ),
    "train": (
        "edgestereo_ros.training.train",
        "train EdgeStereo (paper Sec. 3.5, phases 1-3; phase 4 the camera refinement)",
    ),
    "bag": (
        "edgestereo_ros.tools.bag",
        "run every stereo pair of a rosbag2 and write the outputs to a new bag",
    ),
    "bench": (
        "edgestereo_ros.tools.bench",
        "latency and throughput against StereoSGBM, measured in one run",
    ),
    "adapt": (
        "edgestereo_ros.training.adapt",
        "adapt the network to your camera from unlabeled pairs or a rosbag (self-supervised)",
    ),
    "average": (
        "edgestereo_ros.training.average",
        "the mean of several weights files of one network (a model soup of fine-tuned runs)",
    ),
    "prune": (
        "edgestereo_ros.training.prune",
        "copy a weights file cut back to stage S's camera-grid stages (issue 20's time bar)",
    ),
    "settings": (
        "edgestereo_ros.tools.settings",
        "copy a weights file with other run-time settings (step_median, inference_scale)",
    ),
    "photos": (
        "edgestereo_ros.training.photos",
        "fetch free-licensed photographs from the Debian archive for synthetic data v2",
    ),
}


def build_parser(selected: str | None = None) -> argparse.ArgumentParser:
    """The parser; only the ``selected`` subcommand's module is imported (torch loads lazily)."""
    parser = argparse.ArgumentParser(prog="edgestereo", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        sub_parser = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            module = importlib.import_module(module_name)
            module.add_arguments(sub_parser)
            sub_parser.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    selected = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(selected).parse_args(argv)
    retain_freed_memory()
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
