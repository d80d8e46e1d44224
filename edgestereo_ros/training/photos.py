# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo photos DIR``: fill a cache of free-licensed photographs from the Debian archive
for synthetic data v2 (``edgestereo train --dataset synthetic-v2 --photos DIR``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..data.photo_cache import DEBIAN_PACKAGES, PhotoCacheError, fetch_debian_photos

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("cache", type=Path, help="directory to fill (created if missing)")
    parser.add_argument(
        "--packages",
        nargs="+",
        default=list(DEBIAN_PACKAGES),
        help=f"Debian packages to take images from (default: {' '.join(DEBIAN_PACKAGES)})",
    )
    parser.add_argument("--max-side", type=int, default=1024, help="downscale larger images")


def run(args: argparse.Namespace) -> int:
    try:
        count = fetch_debian_photos(args.cache, tuple(args.packages), max_side=args.max_side)
    except PhotoCacheError as exc:
        print(f"edgestereo photos: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.cache}: {count} distinct photographs (sources in {args.cache}/SOURCES.tsv)")
    return 0
