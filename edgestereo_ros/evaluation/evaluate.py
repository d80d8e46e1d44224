# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo eval``: EdgeStereo and StereoSGBM_3WAY side by side on the same pairs, same run.

Defaults to the Middlebury 2014 Motorcycle pair as scikit-image ships it and a held-out
synthetic set; real datasets open from ``KIND:ROOT``. Metrics as in ``metrics.py``, pooled
over the pairs; time is the mean wall time of one ``predict`` call per pair, after one
untimed warm-up call.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, NamedTuple

import cv2
import numpy as np
import torch
from tqdm import tqdm

from ..stereo.options import add_predictor_arguments, predictor_options
from .metrics import DisparityMetrics, ErrorCounts, error_counts
from .sgbm import SGBM, num_disparities_for

__all__ = [
    "MethodResult",
    "EvaluationTable",
    "evaluate_pairs",
    "open_pairs",
    "add_arguments",
    "run",
]

DEFAULT_DATASETS = ("motorcycle", "synthetic")
COLUMNS = ("EPE (px)", "bad-1 (%)", "bad-2 (%)", "bad-3 (%)", "D1 (%)", "time (ms/pair)")

PredictFn = Callable[[np.ndarray, np.ndarray], Any]  # -> disparity, or a tuple starting with it


class MethodResult(NamedTuple):
    method: str
    metrics: DisparityMetrics
    ms_per_pair: float
    pairs: int


class EvaluationTable(NamedTuple):
    dataset: str
    rows: tuple[MethodResult, ...]
    per_pair: tuple[dict, ...]  # {"name", "method", metric fields..., "ms"}

    def markdown(self) -> str:
        """The table in GitHub markdown, one row per method."""
        first = self.rows[0]
        lines = [
            f"### {self.dataset} ({first.pairs} pair{'s' if first.pairs != 1 else ''}, "
            f"{first.metrics.valid_pixels} valid pixels)",
            "",
            "| Method | " + " | ".join(COLUMNS) + " |",
            "|---|" + "---:|" * len(COLUMNS),
        ]
        for row in self.rows:
            m = row.metrics
            lines.append(
                f"| {row.method} | {m.epe:.3f} | {m.bad1:.2f} | {m.bad2:.2f} | {m.bad3:.2f} | "
                f"{m.d1:.2f} | {row.ms_per_pair:.1f} |"
            )
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {
            "dataset": self.dataset,
            "methods": [
                {
                    "method": r.method,
                    **r.metrics._asdict(),
                    "ms_per_pair": r.ms_per_pair,
                    "pairs": r.pairs,
                }
                for r in self.rows
            ],
            "per_pair": list(self.per_pair),
        }


def _disparity(output: Any, method: str, shape: tuple[int, int]) -> np.ndarray:
    disp = np.asarray(output[0] if isinstance(output, tuple) else output)
    if disp.shape != shape:
        raise ValueError(
            f"method {method!r} returned disparity of shape {disp.shape}; expected the input size "
            f"{shape}"
        )
    return disp


def evaluate_pairs(
    predict_fn: PredictFn,
    pairs: Iterable[Mapping[str, Any]],
    *,
    method: str = "EdgeStereo",
    dataset: str = "pairs",
    sgbm: bool = True,
    num_disparities: int | None = None,
    progress: bool = False,
) -> EvaluationTable:
    """Score ``predict_fn`` and, unless ``sgbm`` is False, StereoSGBM_3WAY on the same ``pairs``.

    Each pair is a mapping with ``left``, ``right`` (uint8 RGB) and ``disparity`` (ground
    truth, invalid <= 0 or non-finite), optionally ``name``. ``num_disparities`` fixes SGBM's
    range; None gives each pair the smallest multiple of 16 covering its ground truth, the
    prior Middlebury hands every algorithm as ``ndisp``.
    """
    names = [method] + ([SGBM.name] if sgbm else [])
    counts = {name: ErrorCounts() for name in names}
    seconds = {name: 0.0 for name in names}
    per_pair: list[dict] = []
    n_pairs = 0
    for index, pair in enumerate(
        tqdm(pairs, desc=dataset, unit="pair", disable=not progress, leave=False)
    ):
        name = str(pair.get("name", index))
        gt = pair.get("disparity")
        if gt is None:
            raise ValueError(
                f"{dataset} pair {name} has no ground-truth disparity; evaluation needs it"
            )
        left, right = pair["left"], pair["right"]
        methods: dict[str, PredictFn] = {method: predict_fn}
        if sgbm:
            finite = np.asarray(gt)[np.isfinite(gt)]
            methods[SGBM.name] = SGBM(
                num_disparities or num_disparities_for(float(finite.max()) if finite.size else 0.0)
            )
        for label, fn in methods.items():
            if n_pairs == 0:
                fn(left, right)  # warm-up, untimed
            start = time.perf_counter()
            disp = _disparity(fn(left, right), label, gt.shape)
            elapsed = time.perf_counter() - start
            pair_counts = error_counts(disp, gt)
            counts[label] += pair_counts
            seconds[label] += elapsed
            per_pair.append(
                {
                    "name": name,
                    "method": label,
                    **pair_counts.summary()._asdict(),
                    "ms": 1000.0 * elapsed,
                }
            )
        n_pairs += 1
    if n_pairs == 0:
        raise ValueError(f"{dataset}: no pairs to evaluate")
    rows = tuple(
        MethodResult(name, counts[name].summary(), 1000.0 * seconds[name] / n_pairs, n_pairs)
        for name in names
    )
    return EvaluationTable(dataset, rows, tuple(per_pair))


def open_pairs(
    spec: str,
    limit: int | None = None,
    synthetic_count: int = 16,
    synthetic_size: tuple[int, int] = (256, 384),
) -> Iterable[dict]:
    """``motorcycle``, ``synthetic`` (the original held-out scenes), ``synthetic:v2`` or
    ``synthetic:SPLIT`` (data v2 and its hard splits, data/splits.py) or a stereo ``KIND:ROOT``
    spec -> lazily loaded pairs (the first ``limit``)."""
    from ..data import loaders

    if spec == "motorcycle":
        return [loaders.motorcycle()]
    if spec.startswith("synthetic:"):
        from ..data.splits import hard_split

        data = hard_split(spec.partition(":")[2], synthetic_count, *synthetic_size)
    elif spec == "synthetic":
        from ..data.synthetic import HELD_OUT_SEED, SyntheticStereo

        height, width = synthetic_size
        data = SyntheticStereo(
            seed=HELD_OUT_SEED, length=synthetic_count, height=height, width=width
        )
    elif spec.partition(":")[0].lower() == "bsds500":
        raise loaders.DatasetError(
            f"dataset {spec!r}: BSDS500 has no disparity; expected motorcycle, synthetic or one of "
            f"{sorted(k for k in loaders.DATASETS if k != 'bsds500')} as KIND:ROOT"
        )
    else:
        data = loaders.open_dataset(spec)
    count = len(data) if limit is None else min(limit, len(data))
    return (data[i] for i in range(count))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # the scores in docs/ were measured with the eager network
    add_predictor_arguments(parser, workers=False, default_backend="eager")
    parser.add_argument(
        "--dataset",
        action="append",
        metavar="SPEC",
        help="motorcycle | synthetic | synthetic:v2 | synthetic:SPLIT (thin, repetitive, "
        "large_disparity, low_texture, photometric, mono) | kitti2012:ROOT | kitti2015:ROOT | "
        "middlebury:ROOT | sceneflow:ROOT; repeatable (default: "
        f"{' and '.join(DEFAULT_DATASETS)})",
    )
    parser.add_argument(
        "--limit", type=int, metavar="N", help="evaluate only the first N pairs of each dataset"
    )
    parser.add_argument(
        "--synthetic-count",
        type=int,
        default=16,
        metavar="N",
        help="held-out synthetic pairs (default 16)",
    )
    parser.add_argument(
        "--synthetic-size",
        type=int,
        nargs=2,
        default=(256, 384),
        metavar=("H", "W"),
        help="synthetic pair size (default 256 384)",
    )
    parser.add_argument(
        "--sgbm-num-disparities",
        type=int,
        metavar="N",
        help="fixed SGBM range, a multiple of 16 (default: cover each pair's ground truth)",
    )
    parser.add_argument(
        "--sgbm-fusion",
        action="store_true",
        help="score the network with SGBM's supported confident pixels in its place, as the "
        "node's sgbm_fusion",
    )
    parser.add_argument(
        "--json",
        type=Path,
        metavar="FILE",
        help="also write the tables, with per-pair rows, as JSON",
    )


def _fusing(predictor) -> PredictFn:
    """``predictor.predict`` followed by the node's ``sgbm_fusion``."""
    from ..stereo.pipeline import fuse_with_sgbm

    def predict(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return fuse_with_sgbm(predictor, predictor.predict(left, right)[0], left, right)

    return predict


def run(args: argparse.Namespace) -> int:
    from ..data.loaders import DatasetError
    from ..model import WeightsError

    if args.limit is not None and args.limit < 1:
        print(f"edgestereo eval: error: --limit must be >= 1, got {args.limit}", file=sys.stderr)
        return 2
    try:
        if args.threads is not None:
            cv2.setNumThreads(args.threads)
        predictor = predictor_options(args).load()
        method = f"EdgeStereo {predictor.name}" + (" + SGBM fusion" if args.sgbm_fusion else "")
        predict_fn = _fusing(predictor) if args.sgbm_fusion else predictor.predict
        sgbm_range = (
            args.sgbm_num_disparities
            or "the smallest multiple of 16 covering each pair's ground truth"
        )
        print(
            f"{method}: weights {Path(predictor.source).name}, inference scale "
            f"{predictor.inference_scale:g}, camera refinement "
            f"{predictor.camera_refinement_state}, step median {predictor.step_median_state}"
        )
        print(f"{SGBM.name}: blockSize 5, numDisparities {sgbm_range}, holes filled (Middlebury)")
        print(f"threads: torch {torch.get_num_threads()}, OpenCV {cv2.getNumThreads()}\n")
        tables = []
        for spec in args.dataset or DEFAULT_DATASETS:
            pairs = open_pairs(spec, args.limit, args.synthetic_count, tuple(args.synthetic_size))
            table = evaluate_pairs(
                predict_fn,
                pairs,
                method=method,
                dataset=spec,
                num_disparities=args.sgbm_num_disparities,
                progress=sys.stderr.isatty(),
            )
            print(table.markdown() + "\n", flush=True)
            tables.append(table)
    except (DatasetError, WeightsError, ValueError) as exc:
        print(f"edgestereo eval: error: {exc}", file=sys.stderr)
        return 2
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "weights": predictor.source,
            "inference_scale": predictor.inference_scale,
            "camera_refinement": predictor.refines_on_camera_grid,
            "step_median": predictor.applies_step_median,
            "sgbm_fusion": args.sgbm_fusion,
            "tables": [t.as_dict() for t in tables],
        }
        args.json.write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.json}")
    return 0
