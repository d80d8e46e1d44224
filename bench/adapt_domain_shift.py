# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Adaptation under a domain shift, scored with ground truth.

``python bench/adapt_domain_shift.py [--domain camera|procedural]``.

Two shifted domains, both seen by a mono camera whose two views differ in gain, gamma and
vignetting, through jpeg compression, at 512 x 384 with larger disparities: ``camera`` keeps
the generator's textures, ``procedural`` has procedural textures only (no photographs: stripes,
checkers, noise) and more untextured layers. The shipped network is adapted on ``--train``
such scenes without their ground truth (``edgestereo adapt``'s library path), then base and
adapted weights are scored on ``--test`` other scenes of that domain, and on the held-out
scenes of the training generator (forgetting), with StereoSGBM_3WAY beside them. The labels
trained on are scored against the ground truth too, beside the base network on their pixels.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.evaluation import evaluate_pairs, open_pairs
from edgestereo_ros.model import StereoPredictor, load_weights
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.training.adaptation import (
    AdaptPair,
    AdaptSettings,
    PreparedPair,
    adapt,
    prepare_pairs,
)

DOMAINS = {
    "camera": SceneSettings(height=384, width=512, max_disparity=(20.0, 110.0)),
    "procedural": SceneSettings(
        height=384,
        width=512,
        max_disparity=(20.0, 110.0),
        photo_probability=0.0,
        textureless_probability=0.15,
    ),
}
TRAIN_SEED, TEST_SEED = 8_000_000, 8_100_000  # far from the training seeds and HELD_OUT_SEED


def _camera(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """One view of the shifted camera: mono, its own gain, gamma and vignetting, then jpeg."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
    h, w = grey.shape
    ys, xs = np.mgrid[0:h, 0:w]
    radius = ((xs - w / 2) ** 2 + (ys - h / 2) ** 2) / (w / 2) ** 2
    grey = (
        (grey ** rng.uniform(0.7, 1.4))
        * rng.uniform(0.6, 1.3)
        * (1 - rng.uniform(0.1, 0.35) * radius)
    )
    encoded = cv2.imencode(
        ".jpg",
        np.clip(grey * 255 + 0.5, 0, 255).astype(np.uint8),
        [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(35, 70))],
    )[1]
    return cv2.cvtColor(cv2.imdecode(encoded, cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2RGB)


def shifted_scene(domain: str, seed: int, index: int) -> dict:
    scene = render_scene(seed, index, DOMAINS[domain])
    rng = np.random.default_rng([seed, index, 1])
    return {
        "left": _camera(rng, scene["left"]),
        "right": _camera(rng, scene["right"]),
        "disparity": scene["disparity"],
        "name": f"shifted {seed}/{index}",
    }


def _score(predictors: dict[str, StereoPredictor], pairs: list[dict], dataset: str) -> list[dict]:
    rows = []
    for i, (method, predictor) in enumerate(predictors.items()):
        table = evaluate_pairs(
            predictor.predict, pairs, method=method, dataset=dataset, sgbm=i == 0
        )
        rows += [
            {
                "dataset": dataset,
                "method": r.method,
                "epe": r.metrics.epe,
                "bad1": r.metrics.bad1,
                "bad3": r.metrics.bad3,
            }
            for r in table.rows
        ]
    return rows


def label_quality(prepared: list[PreparedPair], truths: list[np.ndarray]) -> dict:
    """EPE and bad-3 of the labels trained on, and of the base network on the same pixels."""
    label_err, base_err = [], []
    for item, gt in zip(prepared, truths):
        kept = np.isfinite(item.labels) & (gt > 0)
        label_err.append(np.abs(item.labels - gt)[kept])
        base_err.append(np.abs(item.base - gt)[kept])
    label, base = np.concatenate(label_err), np.concatenate(base_err)
    return {
        "labels_epe": float(label.mean()),
        "labels_bad3": float(100 * (label > 3).mean()),
        "base_epe": float(base.mean()),
        "base_bad3": float(100 * (base > 3).mean()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", choices=sorted(DOMAINS), default="camera")
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    parser.add_argument(
        "--train", type=int, default=12, help="unlabeled shifted scenes to adapt on"
    )
    parser.add_argument("--test", type=int, default=16, help="held-out shifted scenes to score")
    parser.add_argument(
        "--synthetic-count", type=int, default=64, help="held-out scenes of the training generator"
    )
    parser.add_argument("--minutes", type=float, default=5.0)
    parser.add_argument(
        "--iterations", type=int, help="a fixed budget instead of --minutes (runs compared)"
    )
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    base, _ = load_weights(args.weights)
    scenes = [shifted_scene(args.domain, TRAIN_SEED, i) for i in range(args.train)]
    prepared, span = prepare_pairs(
        base, [AdaptPair(s["left"], s["right"], s["name"]) for s in scenes]
    )
    quality = label_quality(prepared, [s["disparity"] for s in scenes])
    result = adapt(base, prepared, AdaptSettings(minutes=args.minutes, iterations=args.iterations))
    confident = 100 * np.mean([np.isfinite(p.sgbm).mean() for p in prepared])
    labelled = 100 * np.mean([p.label_fraction for p in prepared])
    print(
        f"{args.domain}: adapted for {result.iterations} iterations in {result.seconds:.0f} s "
        f"(SGBM numDisparities {span}; confident on {confident:.1f} %, labels on {labelled:.1f} %)"
    )
    print(
        "labels against the ground truth: EPE {labels_epe:.3f} px, bad-3 {labels_bad3:.2f} %; "
        "the base network on those pixels: {base_epe:.3f} px, {base_bad3:.2f} %".format(**quality)
    )
    predictors = {"base": StereoPredictor(base), "adapted": StereoPredictor(result.model)}
    test = [shifted_scene(args.domain, TEST_SEED, i) for i in range(args.test)]
    rows = _score(predictors, test, f"{args.domain} (held out)")
    rows += _score(
        predictors,
        list(open_pairs("synthetic", synthetic_count=args.synthetic_count)),
        "synthetic (held out)",
    )
    print("| dataset | method | EPE (px) | bad-1 (%) | bad-3 (%) |\n|---|---|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['dataset']} | {r['method']} | {r['epe']:.3f} | {r['bad1']:.2f} "
            f"| {r['bad3']:.2f} |"
        )
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "domain": args.domain,
                    "iterations": result.iterations,
                    "labels": quality,
                    "rows": rows,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
