# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench`` without ``--e2e``: ``StereoPredictor.predict`` (numpy in, numpy out) on
the Motorcycle pair resized to each size, for every preset and backend, beside
StereoSGBM_3WAY and a float32 matmul on the same threads (bench/README.md, "Predictor")."""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...stereo.options import PredictorOptions, predictor_options
from .inputs import SGBM_BLOCK_SIZE, motorcycle_pair, parse_size, sgbm_disparities_for
from .machine import machine_info, machine_line, matmul_gflops
from .report import RANDOM_INIT, TARGETS, log, met, stats

__all__ = ["add_arguments", "predictor_bench", "predictor_markdown", "PREDICTOR_THREADS"]

SIZES = "640x480,1242x375,1280x720"
PREDICTOR_THREADS = 2  # --threads of the predictor bench: the two cores of the reference machine
PROFILED_RUNS = 3  # predict calls under torch.profiler for the time inside convolutions


def _sizes(text: str) -> list[tuple[int, int]]:
    return [parse_size(part) for part in text.split(",") if part]


def _names(text: str) -> list[str]:
    return [part for part in text.split(",") if part]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The predictor bench's own flags (the network's come from ``add_predictor_arguments``)."""
    from ...stereo.backends import BACKENDS

    group = parser.add_argument_group("predictor bench (without --e2e)")
    group.add_argument(
        "--sizes",
        type=_sizes,
        default=_sizes(SIZES),
        metavar="WxH,...",
        help=f"input sizes (default {SIZES})",
    )
    group.add_argument(
        "--presets",
        type=_names,
        default=["lite", "paper"],
        metavar="P,...",
        help="network presets (default lite,paper); --weights FILE stands for its preset",
    )
    group.add_argument(
        "--backends",
        type=_names,
        default=list(BACKENDS),
        metavar="B,...",
        help=f"backends compared (default all: {','.join(BACKENDS)})",
    )
    for flag, default, what in (
        ("--warmup", 3, "untimed runs before timing"),
        ("--repeats", 20, "timed runs per row, SGBM included"),
        ("--warmup-paper", 1, "warm-up runs for the paper preset"),
        ("--repeats-paper", 3, "timed runs for the paper preset"),
    ):
        group.add_argument(
            flag, type=int, default=default, metavar="N", help=f"{what} (default {default})"
        )
    group.add_argument(
        "--sgbm-disparities",
        type=int,
        default=0,
        metavar="N",
        help="SGBM numDisparities; 0 = 64 scaled with the width from 741 px (default)",
    )
    group.add_argument(
        "--matmul-size",
        type=int,
        default=2048,
        metavar="N",
        help="N x N float32 torch.mm reference (default 2048)",
    )


def _networks(presets: list[str], weights: str | None) -> list[tuple[str, object, str]]:
    """(preset, eval model, weights label) per preset, ``weights`` a path or a shipped name;
    presets without weights get random init."""
    import torch

    from ...model import StereoPredictor, WeightsError, build_model, load_weights
    from ...model.predictor import shipped_or_path

    given = load_weights(shipped_or_path(weights))[0] if weights is not None else None
    if given is not None and given.config.preset not in presets:
        raise ValueError(
            f"--weights {weights} holds a '{given.config.preset}' network; expected one of "
            f"--presets {','.join(presets)}"
        )
    networks = []
    for preset in presets:
        if given is not None and given.config.preset == preset:
            networks.append((preset, given, shipped_or_path(weights).name))
            continue
        if preset == "lite":
            try:
                shipped = StereoPredictor.from_pretrained(backend="eager")
                networks.append((preset, shipped.model, Path(shipped.source).name))
                continue
            except WeightsError:
                pass
        torch.manual_seed(0)
        networks.append((preset, build_model(preset).eval(), RANDOM_INIT))
    return networks


def _time_predictor(
    predictor, left: np.ndarray, right: np.ndarray, warmup: int, repeats: int
) -> tuple[list[float], list[float], float]:
    """Per-run ``predict`` ms and network-forward ms after ``warmup`` runs,
    and the first run's ms."""
    started: list[float] = []
    network_ms: list[float] = []
    hooks = (
        predictor.model.register_forward_pre_hook(lambda *_: started.append(time.perf_counter())),
        predictor.model.register_forward_hook(
            lambda *_: network_ms.append((time.perf_counter() - started[-1]) * 1e3)
        ),
    )
    total_ms = []
    try:
        for _ in range(warmup + repeats):
            start = time.perf_counter()
            predictor.predict(left, right)
            total_ms.append((time.perf_counter() - start) * 1e3)
    finally:
        for hook in hooks:
            hook.remove()
    return total_ms[warmup:], network_ms[warmup:], total_ms[0]


def _convolution_ms(predictor, left: np.ndarray, right: np.ndarray, runs: int) -> float:
    """Mean ms per pair spent inside the network's convolutions (``aten::_convolution``, layout
    reorders included), from ``runs`` profiled ``predict`` calls; eager and traced graphs alike."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(runs):
            predictor.predict(left, right)
    total_us = sum(
        event.cpu_time_total for event in prof.key_averages() if event.key == "aten::_convolution"
    )
    return total_us / 1e3 / runs


def _sgbm_row(left: np.ndarray, right: np.ndarray, args: argparse.Namespace, log) -> dict:
    """StereoSGBM_3WAY on the pair: the row every network row of its size is compared with."""
    from ...evaluation.sgbm import SGBM

    height, width = left.shape[:2]
    disparities = args.sgbm_disparities or sgbm_disparities_for(width)
    sgbm = SGBM(disparities, SGBM_BLOCK_SIZE, fill=False)
    warmup, times = min(args.warmup, 2), []
    for _ in range(warmup + args.repeats):
        start = time.perf_counter()
        sgbm(left, right)
        times.append((time.perf_counter() - start) * 1e3)
    latency = stats(times[warmup:])
    log(
        f"{width}x{height} StereoSGBM_3WAY ({disparities} disparities): "
        f"{latency['median']:.1f} ms median"
    )
    return {
        "method": "StereoSGBM_3WAY",
        "backend": "opencv",
        "size": [width, height],
        "inference_size": [width, height],
        "weights": "",
        "num_disparities": disparities,
        "block_size": SGBM_BLOCK_SIZE,
        "latency_ms": latency,
        "pairs_per_s": 1e3 / latency["median"],
        "sgbm_ratio": 1.0,
    }


def _gflops(model, preset: str, height: int, width: int, inference: tuple, cache: dict) -> dict:
    """GFLOP per op of one pair, counted once per (preset, size, inference size)."""
    from ...model.flops import gflops_by_op

    key = (preset, (width, height), inference)
    if key not in cache:
        cache[key] = gflops_by_op(model, height, width, inference)
    return cache[key]


def _timed_network(
    predictor, left: np.ndarray, right: np.ndarray, counts: tuple[int, int], by_op: dict
) -> dict:
    """The timed columns of a network row, its GFLOP per op ``by_op`` given."""
    total, network, first = _time_predictor(predictor, left, right, *counts)
    conv_ms = _convolution_ms(predictor, left, right, PROFILED_RUNS)
    gflop, conv_gflop = sum(by_op.values()), by_op.get("convolution", 0.0)
    return {
        "warmup": counts[0],
        "first_ms": first,
        "latency_ms": stats(total),
        "network_ms": stats(network),
        "pairs_per_s": 1e3 / float(np.median(total)),
        "gflop": gflop,
        "gflops_per_s": gflop / (float(np.median(network)) / 1e3),
        "conv_gflop": conv_gflop,
        "conv_ms": conv_ms,
        "conv_gflops_per_s": conv_gflop / (conv_ms / 1e3),
    }


def _network_row(network: tuple, backend: str, pair: tuple, options, counts, cache: dict) -> dict:
    """One (preset, backend) row at the pair's size; a failure becomes the row's ``error``."""
    from ...stereo.backends import make_predictor

    preset, model, label = network
    height, width = pair[0].shape[:2]
    row = {
        "method": preset,
        "backend": backend,
        "size": [width, height],
        "weights": label,
        "random_init": label == RANDOM_INIT,
    }
    try:
        predictor = make_predictor(
            backend, model, num_threads=options.threads, inference_scale=options.inference_scale
        )
        predictor.applies_step_median = options.step_median
        predictor.step_median_weighting = options.step_median_weighting
        inf_h, inf_w = predictor.inference_size(height, width)
        by_op = _gflops(model, preset, height, width, (inf_h, inf_w), cache)
        row.update(inference_size=[inf_w, inf_h], **_timed_network(predictor, *pair, counts, by_op))
    except (RuntimeError, OSError, ValueError) as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
    return row


def _size_rows(args, options, networks, size: tuple[int, int], cache: dict, log) -> list[dict]:
    """The SGBM row and every network row at one size."""
    pair = motorcycle_pair(*size)
    sgbm = _sgbm_row(*pair, args, log)
    rows = [sgbm]
    for network in networks:
        paper = network[0] == "paper"
        counts = (args.warmup_paper, args.repeats_paper) if paper else (args.warmup, args.repeats)
        for backend in args.backends:
            row = _network_row(network, backend, pair, options, counts, cache)
            name = f"{size[0]}x{size[1]} {network[0]}/{backend}"
            if "error" in row:
                log(f"{name}: failed: {row['error']}")
            else:
                row["sgbm_ratio"] = row["latency_ms"]["median"] / sgbm["latency_ms"]["median"]
                log(
                    f"{name}: {row['latency_ms']['median']:.1f} ms median, "
                    f"{row['sgbm_ratio']:.2f}x SGBM"
                )
            rows.append(row)
    return rows


def _options(args: argparse.Namespace) -> PredictorOptions:
    """The predictor flags as this bench takes them: ``--threads`` default 2, ``--backends``
    instead of ``--backend``; the GFLOP count cannot leave the camera refinement out."""
    from ...stereo.backends import BACKENDS

    unknown = [b for b in args.backends if b not in BACKENDS]
    if unknown:
        raise ValueError(
            f"unknown --backends {','.join(unknown)}; expected some of {','.join(BACKENDS)}"
        )
    options = predictor_options(args)
    if not options.camera_refinement:
        raise ValueError(
            "--no-camera-refinement applies to --e2e only: the predictor bench's GFLOP columns "
            "count the weights' camera refinement"
        )
    return replace(options, threads=options.threads or PREDICTOR_THREADS)


def predictor_bench(args: argparse.Namespace, log=log) -> dict:
    """Every (size, preset, backend) row plus one SGBM row per size; returns the JSON report."""
    import cv2
    import torch

    options = _options(args)
    torch.set_num_threads(options.threads)
    cv2.setNumThreads(options.threads)
    matmul: dict = {"size": args.matmul_size, "gflops_start": matmul_gflops(args.matmul_size)}
    size = args.matmul_size
    log(f"matmul {size}x{size} float32: {matmul['gflops_start']:.1f} GFLOP/s")
    report = {
        "machine": machine_info(options.threads),
        "config": {"inference_scale": options.inference_scale},
        "matmul": matmul,
        "rows": [],
    }
    networks = _networks(args.presets, options.weights or None)
    cache: dict = {}
    for size in args.sizes:
        report["rows"] += _size_rows(args, options, networks, size, cache, log)
    matmul["gflops_end"] = matmul_gflops(args.matmul_size)
    matmul["gflops"] = reference = max(matmul["gflops_start"], matmul["gflops_end"])
    for row in report["rows"]:
        if "gflops_per_s" in row:
            row["matmul_share"] = row["gflops_per_s"] / reference
            row["conv_matmul_share"] = row["conv_gflops_per_s"] / reference
    return report


TABLE_HEADER = [
    "| size | method | backend | weights | inference size | median ms | p95 ms | pairs/s | "
    "network ms | 1st ms | GFLOP | GFLOP/s | % matmul | conv ms | conv GFLOP/s | conv % "
    "matmul | x SGBM |",
    "|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
]


def _network_cells(row: dict) -> list[str]:
    if "network_ms" not in row:
        return ["-"] * 8
    return [
        f"{row['network_ms']['median']:.1f}",
        f"{row['first_ms']:.0f}",
        f"{row['gflop']:.2f}",
        f"{row['gflops_per_s']:.1f}",
        f"{row['matmul_share']:.0%}",
        f"{row['conv_ms']:.1f}",
        f"{row['conv_gflops_per_s']:.1f}",
        f"{row['conv_matmul_share']:.0%}",
    ]


def _table_line(row: dict) -> str:
    size = "{}x{}".format(*row["size"])
    if "error" in row:
        return (
            f"| {size} | {row['method']} | {row['backend']} | {row['weights']} | failed: "
            f"{row['error']} |" + " |" * 12
        )
    method = row["method"]
    if "num_disparities" in row:
        method = f"{method} ({row['num_disparities']} disp)"
    latency = row["latency_ms"]
    cells = [
        size,
        method,
        row["backend"],
        row["weights"] or "-",
        "{}x{}".format(*row["inference_size"]),
        f"{latency['median']:.1f}",
        f"{latency['p95']:.1f}",
        f"{row['pairs_per_s']:.2f}",
        *_network_cells(row),
        f"{row['sgbm_ratio']:.2f}",
    ]
    return "| " + " | ".join(cells) + " |"


def _target_lines(rows: list[dict]) -> list[str]:
    """Issue 5's predictor targets, for lite at 640x480."""
    targets = [
        row
        for row in rows
        if row["method"] == "lite" and row["size"] == [640, 480] and "error" not in row
    ]
    if not targets:
        return []
    lines = ["", "## Targets (issue 5, lite at 640x480)", ""]
    for row in targets:
        ratio, share = row["sgbm_ratio"], row["conv_matmul_share"]
        lines.append(
            f"- {row['backend']}: {ratio:.2f}x StereoSGBM_3WAY's time (target <= "
            f"{TARGETS['sgbm_ratio']:g}x: {met(ratio <= TARGETS['sgbm_ratio'])}); convolutions "
            f"at {share:.0%} of the matmul GFLOP/s (target >= {TARGETS['matmul_share']:.0%}: "
            f"{met(share >= TARGETS['matmul_share'])}); the whole network at "
            f"{row['matmul_share']:.0%}"
        )
    return lines


def predictor_markdown(report: dict) -> str:
    matmul = report["matmul"]
    scale = report.get("config", {}).get("inference_scale")
    lines = [
        "# edgestereo bench: predictor",
        "",
        f"Machine: {machine_line(report['machine'])}.",
        "Input: Middlebury 2014 Motorcycle (scikit-image) resized to each size. StereoSGBM: "
        f"MODE_SGBM_3WAY, blockSize {SGBM_BLOCK_SIZE}, no hole filling, same threads."
        + (f" Networks at inference scale {scale:g} (--inference-scale)." if scale else ""),
        f"Matmul reference ({matmul['size']}x{matmul['size']} float32 torch.mm): "
        f"{matmul['gflops_start']:.1f} GFLOP/s at the start, {matmul['gflops_end']:.1f} at the "
        "end; shares use the higher.",
        "",
        *TABLE_HEADER,
        *(_table_line(row) for row in report["rows"]),
    ]
    if any(row.get("random_init") for row in report["rows"]):
        lines += [
            "",
            f"Rows marked '{RANDOM_INIT}' ran untrained weights: the timing is valid, the maps "
            "are not.",
        ]
    return "\n".join(lines + _target_lines(report["rows"])) + "\n"
