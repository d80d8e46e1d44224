# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo select BASE CANDIDATE...``: the rule that decides whether weights become the
default, scored on many sets at once so that no single pair decides.

Every weights file is scored on Motorcycle, the original held-out synthetic scenes, the held-out
v2 scenes (the aggregate) and each named hard split (data/splits.py), at the weights' default
inference scale and at 1.0. A candidate passes only if it is better than the base on Motorcycle
(EPE and bad-3) and on the aggregate (EPE), and neither a hard split nor the original held-out
scenes got worse (EPE up by more than ``tolerance``, a noise margin) at either scale. Beside the
verdict it prints each candidate's Motorcycle differences with their block-bootstrap intervals
(noise.py): how much of a gain on the one real pair is the pair's own regions; with ``--runs``,
also how far runs of one recipe that differ only in their seed lie apart there, a wider floor.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
import torch

from ..data.splits import HARD_SPLITS
from .evaluate import evaluate_pairs, open_pairs
from .noise import Difference, block_bootstrap

__all__ = [
    "SELECTION_SETS",
    "Score",
    "Scored",
    "Verdict",
    "score_weights",
    "motorcycle_noise",
    "seed_spread",
    "verdict",
    "add_arguments",
    "run",
]

AGGREGATE = "synthetic:v2"
SELECTION_SETS = ("motorcycle", "synthetic", AGGREGATE) + tuple(
    f"synthetic:{s}" for s in HARD_SPLITS
)


@dataclass(frozen=True)
class Score:
    weights: str
    dataset: str
    scale: float
    at_default: bool  # scored at the weights' own inference scale
    epe: float
    bad3: float


@dataclass(frozen=True)
class Verdict:
    weights: str
    passes: bool
    reasons: tuple[str, ...]  # why it fails; empty when it passes


class Scored(NamedTuple):
    """A weights file's scores, and its Motorcycle disparity at each scale (key: at_default)."""

    scores: list[Score]
    motorcycle: dict[bool, np.ndarray]


def _recording(predict: Callable, maps: dict[bool, np.ndarray], key: bool) -> Callable:
    """``predict``, keeping the disparity of its last call in ``maps[key]``."""

    def recorded(left: np.ndarray, right: np.ndarray):
        output = predict(left, right)
        maps[key] = np.asarray(output[0] if isinstance(output, tuple) else output)
        return output

    return recorded


def score_weights(weights: Path | None, scales: tuple[float | None, ...], count: int) -> Scored:
    """EPE and bad-3 of ``weights`` on every selection set at each scale (None = its default)."""
    from ..model import StereoPredictor

    scores = []
    maps: dict[bool, np.ndarray] = {}
    for scale in scales:
        predictor = StereoPredictor.from_pretrained(weights, inference_scale=scale)
        for spec in SELECTION_SETS:
            predict = predictor.predict
            if spec == "motorcycle":
                predict = _recording(predict, maps, scale is None)
            table = evaluate_pairs(
                predict,
                open_pairs(spec, synthetic_count=count),
                sgbm=False,
                dataset=spec,
            )
            metrics = table.rows[0].metrics
            scores.append(
                Score(
                    str(predictor.source),
                    spec,
                    predictor.inference_scale,
                    scale is None,
                    metrics.epe,
                    metrics.bad3,
                )
            )
    return Scored(scores, maps)


def motorcycle_noise(base: Scored, candidate: Scored) -> dict[bool, tuple[Difference, ...]]:
    """The candidate's Motorcycle EPE and bad-3 differences from the base at each scale, with
    their block-bootstrap intervals."""
    from ..data.loaders import motorcycle

    gt = motorcycle()["disparity"]
    return {
        key: block_bootstrap(base.motorcycle[key], candidate.motorcycle[key], gt)
        for key in base.motorcycle
    }


def seed_spread(runs: list[list[Score]]) -> dict[bool, tuple[float, float]]:
    """The largest minus the smallest Motorcycle EPE and bad-3 of ``runs`` (the scores of runs of
    one recipe, seeds apart) at each scale (key: at_default)."""
    if len(runs) < 2:
        raise ValueError(f"a seed spread needs at least two runs, got {len(runs)}")
    spread = {}
    for at_default in (True, False):
        ours = [
            s
            for run in runs
            for s in run
            if (s.dataset, s.at_default) == ("motorcycle", at_default)
        ]
        epe, bad3 = [s.epe for s in ours], [s.bad3 for s in ours]
        spread[at_default] = (max(epe) - min(epe), max(bad3) - min(bad3))
    return spread


def verdict(base: list[Score], candidate: list[Score], tolerance: float = 0.01) -> Verdict:
    """Whether ``candidate`` may replace ``base`` under the rule in the module docstring."""
    ours = {(s.dataset, s.at_default): s for s in candidate}
    reasons = []
    for ref in base:
        mine = ours[(ref.dataset, ref.at_default)]
        where = f"{ref.dataset} at scale {'default' if ref.at_default else f'{ref.scale:g}'}"
        compared = f"EPE {mine.epe:.3f} vs {ref.epe:.3f}, bad-3 {mine.bad3:.2f} vs {ref.bad3:.2f}"
        if ref.dataset == "motorcycle" and ref.at_default:
            if not (mine.epe < ref.epe and mine.bad3 < ref.bad3):
                reasons.append(f"not better on {where} ({compared})")
        elif ref.dataset == AGGREGATE and ref.at_default and not mine.epe < ref.epe:
            reasons.append(f"not better on {where} ({compared})")
        elif ref.dataset.startswith("synthetic") and mine.epe > ref.epe * (1 + tolerance):
            reasons.append(f"worse on {where} ({compared})")
    return Verdict(candidate[0].weights, not reasons, tuple(reasons))


def markdown(base: list[Score], candidates: list[list[Score]]) -> str:
    """One row per set and scale: EPE / bad-3 of the base, then of each candidate with its EPE
    ratio to the base."""
    header = (
        "| set | scale | base EPE / bad-3 | "
        + " | ".join(f"{Path(c[0].weights).name} EPE / bad-3 (EPE ratio)" for c in candidates)
        + " |"
    )
    lines = [header, "|" + "---|" * (3 + len(candidates))]
    for i, ref in enumerate(base):
        cells = [f"{c[i].epe:.3f} / {c[i].bad3:.2f} ({c[i].epe / ref.epe:.3f})" for c in candidates]
        lines.append(
            f"| {ref.dataset} | {ref.scale:g} | {ref.epe:.3f} / {ref.bad3:.2f} | "
            + " | ".join(cells)
            + " |"
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("base", type=Path, help="the current default weights (.safetensors)")
    parser.add_argument("candidates", type=Path, nargs="+", help="weights to judge against it")
    parser.add_argument("--count", type=int, default=16, help="held-out scenes per set")
    parser.add_argument("--threads", type=int, help="torch threads")
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.01,
        help="a hard split counts as worse above (1 + this) x the base's EPE",
    )
    parser.add_argument(
        "--runs",
        type=Path,
        nargs="+",
        help="candidates that are runs of one recipe, seeds apart: print their Motorcycle spread",
    )
    parser.add_argument("--json", type=Path, help="also write every score and verdict as JSON")


def _print_spread(runs: list[Path], spread: dict[bool, tuple[float, float]]) -> None:
    names = ", ".join(path.name for path in runs)
    for at_default, (epe, bad3) in spread.items():
        where = "the default scale" if at_default else "scale 1"
        print(
            f"Seed spread of {names} on Motorcycle at {where}: EPE {epe:.3f} px, bad-3 "
            f"{bad3:.2f} points (a difference within it is no gain of the recipe)"
        )


def _payload(
    base: Scored, candidates: list[Scored], verdicts: list[Verdict], noise: list, runs, spread
) -> dict:
    """Every score, verdict and Motorcycle interval, and the runs' seed spread where ``--runs``
    named them, as ``--json`` writes them."""
    payload = {
        "base": [asdict(s) for s in base.scores],
        "candidates": [[asdict(s) for s in c.scores] for c in candidates],
        "verdicts": [asdict(v) for v in verdicts],
        "motorcycle_noise": [
            {("default" if k else "1.0"): [d._asdict() for d in pair] for k, pair in n.items()}
            for n in noise
        ],
    }
    if spread is not None:
        payload["seed_spread"] = {"runs": [str(path) for path in runs]} | {
            ("default" if k else "1.0"): dict(zip(("epe", "bad3"), v)) for k, v in spread.items()
        }
    return payload


def _runs_error(runs: list[Path] | None, candidates: list[Path]) -> str:
    """What is wrong with ``--runs`` (empty when nothing is, or it was not given)."""
    outside = [str(path) for path in runs or [] if path not in candidates]
    if outside:
        return f"not a candidate: {', '.join(outside)}"
    return "got one" if runs is not None and len(runs) < 2 else ""


def run(args: argparse.Namespace) -> int:
    from ..model import WeightsError

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    error = _runs_error(args.runs, args.candidates)
    if error:
        print(
            f"edgestereo select: error: --runs takes two or more of the candidates; {error}",
            file=sys.stderr,
        )
        return 2
    try:
        base = score_weights(args.base, (None, 1.0), args.count)
        candidates = [score_weights(path, (None, 1.0), args.count) for path in args.candidates]
    except (WeightsError, ValueError) as exc:
        print(f"edgestereo select: error: {exc}", file=sys.stderr)
        return 2
    print(markdown(base.scores, [c.scores for c in candidates]) + "\n")
    verdicts = [verdict(base.scores, c.scores, args.tolerance) for c in candidates]
    noise = [motorcycle_noise(base, c) for c in candidates]
    for v, differences in zip(verdicts, noise):
        print(f"{v.weights}: " + ("PASSES" if v.passes else "fails: " + "; ".join(v.reasons)))
        for at_default, pair in differences.items():
            where = "the default scale" if at_default else "scale 1"
            print(f"  Motorcycle at {where}: " + ", ".join(d.text() for d in pair))
    runs = [candidates[args.candidates.index(path)].scores for path in args.runs or []]
    spread = seed_spread(runs) if runs else None
    if spread is not None:
        _print_spread(args.runs, spread)
    if args.json is not None:
        payload = _payload(base, candidates, verdicts, noise, args.runs, spread)
        args.json.write_text(json.dumps(payload, indent=2))
    return 0 if any(v.passes for v in verdicts) else 1
