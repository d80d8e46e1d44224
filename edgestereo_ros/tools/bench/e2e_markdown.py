# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The ``--e2e`` report as e2e.md: one table of measures beside issue 5's targets, under the
sentence that says what ran (bench/README.md lists the rows)."""

from __future__ import annotations

from ...stereo.workers import describe_workers
from .machine import machine_line
from .report import RANDOM_INIT, TARGETS, cell, met

__all__ = ["e2e_markdown"]

CPU_ROLES = ("executor", "other node threads", "bench process (feeder)")


def _cpu_cell(shares: dict | None) -> str:
    if not shares:
        return "n/a"
    workers = " + ".join(f"{share:.0%}" for share in shares["per inference worker"])
    roles = (f"{shares[role]:.0%}" for role in CPU_ROLES)
    return " / ".join([f"{shares['inference workers']:.0%} ({workers})", *roles])


def _output_rows(report: dict) -> list[tuple[str, str, str]]:
    """Rates, latency and the spacing of the outputs, as the bench received them."""
    latency, interval = report["latency_ms"] or {}, report["output_interval_ms"] or {}
    rate, p95 = report["output_rate_hz"], latency.get("p95")
    rows = [
        ("input rate Hz", cell(report["input_rate_hz"], ".1f"), ""),
        (
            "output rate Hz",
            cell(rate, ".1f"),
            f">= {TARGETS['rate_hz']:g}: {met(rate >= TARGETS['rate_hz'])}",
        ),
    ]
    if report["config"].get("points2"):
        rows.append(("points2 rate Hz", cell(report["points_rate_hz"], ".1f"), ""))
    spacing = " / ".join(cell(interval.get(k), ".0f") for k in ("min", "median", "p95"))
    return rows + [
        ("latency p50 ms (receipt - stamp)", cell(latency.get("median"), ".1f"), ""),
        (
            "latency p95 ms",
            cell(p95, ".1f"),
            f"<= {TARGETS['latency_p95_ms']:g}: "
            f"{met(p95 is not None and p95 <= TARGETS['latency_p95_ms'])}",
        ),
        (
            "stamp interval between outputs ms, min / p50 / p95 (cv)",
            f"{spacing} ({cell(interval.get('cv'), '.2f')})",
            "",
        ),
    ]


def _count_rows(report: dict) -> list[tuple[str, str, str]]:
    """Dropped and lost pairs, and where target_rate_hz left the node."""
    rows = [("dropped pairs (node /diagnostics)", str(report["dropped_pairs"]), "")]
    if report["config"].get("target_rate_hz"):
        values = report["diagnostics"]
        rows.append(
            (
                "operating point at the end (target_rate_hz)",
                f"inference scale {values.get('inference scale', 'n/a')}, refinement "
                f"{values.get('camera refinement', 'n/a')}; {values.get('rate control', 'n/a')}",
                "",
            )
        )
    sent = f"{report['not_published']} of {report['pairs_sent']}"
    return rows + [("pairs sent but not published", sent, "")]


def _timing_rows(report: dict) -> list[tuple[str, str, str]]:
    """The node's own stage times (/diagnostics) and the CPU each role used."""
    timing = report["node_timing"] or {}
    inference, share = timing.get("inference_ms", {}), timing.get("overhead_share")
    stages = ", ".join(
        f"{stage} {ms:.1f}" for stage, ms in timing.get("stages_ms_mean", {}).items()
    )
    return [
        (
            "inference ms mean / p95",
            f"{cell(inference.get('mean'), '.1f')} / {cell(inference.get('p95'), '.1f')}",
            "",
        ),
        ("receive + conversion ms per pair", cell(timing.get("receive_ms_mean"), ".2f"), ""),
        (
            "message building + publishing ms per pair",
            cell(timing.get("publish_ms_mean"), ".2f"),
            "",
        ),
        ("node stage means ms (/diagnostics)", stages or "n/a", ""),
        (
            "node overhead / inference",
            cell(share, ".1%"),
            f"<= {TARGETS['overhead_share']:.0%}: "
            f"{met(share is not None and share <= TARGETS['overhead_share'])}",
        ),
        (
            "CPU, % of one core: inference workers (each) / executor thread / other node threads "
            "/ the bench's feeder process",
            _cpu_cell(report.get("cpu_share")),
            "",
        ),
    ]


def _setup_line(config: dict) -> str:
    """The sentence under the machine line: inputs, window, weights and the node's settings."""
    images = "image_raw (rectified by the node)" if config.get("rectify") else "image_rect"
    refinement = "" if config.get("camera_refinement", True) else ", camera refinement off"
    refinement += "" if config.get("step_median", True) else ", step median off"
    if config.get("step_median_weighting", "colour") != "colour":
        refinement += f", step median weighted by {config['step_median_weighting']}"
    if config.get("min_confidence"):
        refinement += f", min_confidence {config['min_confidence']:g} (confidence on every pair)"
    if config.get("sgbm_fusion"):
        refinement += ", sgbm_fusion on"
    points = (
        f"; points2 ({config['points2']} points) published (max_disparity_spread 2) and received"
        if config.get("points2")
        else ""
    )
    return (
        f"Input: Motorcycle resized to {config['size'][0]}x{config['size'][1]} "
        f"{config['encoding']}, left/right {images} and camera_info at {config['rate_hz']:g} Hz "
        f"({config['input_qos']}), {config['duration_s']:.1f} s measured after "
        f"{config['warmup_s']:g} s of warm-up; weights {config['weights']}; {config['backend']} "
        f"backend, inference scale {config['inference_scale'] or 'of the weights'}{refinement}; "
        f"{describe_workers(config['inference_workers'], config['threads'])}; Fast DDS profile "
        f"{config['fastdds_profile']}{points}."
    )


def _notes(report: dict) -> list[str]:
    notes = []
    warmup = (report["node_timing"] or {}).get("warmup_pairs_in_means", 0)
    if warmup:
        notes.append(
            f"The node's means cover its last pairs, {warmup} of them before the window (warm-up, "
            "the first pair's tracing included): measure longer for the window alone."
        )
    if report["config"]["random_init"]:
        notes.append(f"Weights: {RANDOM_INIT}; the timing is valid, the maps are not.")
    return [line for note in notes for line in ("", note)]


def e2e_markdown(report: dict) -> str:
    rows = _output_rows(report) + _count_rows(report) + _timing_rows(report)
    lines = [
        "# edgestereo bench --e2e: the node over loopback DDS",
        "",
        f"Machine: {machine_line(report['machine'])}.",
        _setup_line(report["config"]),
        "",
        "| measure | value | target (issue 5) |",
        "|---|---:|---|",
        *(f"| {name} | {value} | {target} |" for name, value, target in rows),
    ]
    return "\n".join(lines + _notes(report)) + "\n"
