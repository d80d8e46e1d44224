# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The node's own stage times, as its ``/diagnostics`` reports them (``EdgeStereoNode``'s
``stage_times``), turned into the e2e report's per-pair timing: receive, inference, and the
node's work around inference, and their share of the inference time."""

from __future__ import annotations

from ...ros.diagnostics import WINDOW  # pairs (receive: image callbacks) the node's means cover

__all__ = ["AROUND_INFERENCE", "node_timing"]

# the stages a worker runs around inference, each "<stage> ms mean" where the node has it
AROUND_INFERENCE = ("decode", "rectify", "depth/points2", "build", "publish")


def _ms(report: dict, key: str) -> float | None:
    """A '... ms ...' value of the report; None where absent or 'n/a' (no pair yet)."""
    try:
        return float(report[key])
    except (KeyError, ValueError):
        return None


def _published(report: dict) -> int:
    return int(report.get("pairs published", 0))


def node_timing(first: dict, last: dict) -> dict | None:
    """Per pair, from the node's report ``last`` (after the window; ``first`` came before it):
    receive (both image callbacks), inference mean and p95, the stages around inference and
    their sum, and the overhead (receive + those) over inference. None before any pair."""
    receive = _ms(last, "receive ms mean")
    inference = {"mean": _ms(last, "inference ms mean"), "p95": _ms(last, "inference ms p95")}
    stages = {stage: _ms(last, f"{stage} ms mean") for stage in AROUND_INFERENCE}
    stages = {stage: ms for stage, ms in stages.items() if ms is not None}
    if receive is None or inference["mean"] is None or "publish" not in stages:
        return None
    pairs = _published(last) - _published(first)
    received, published = 2.0 * receive, sum(stages.values())
    overhead = received + published
    return {
        "pairs": pairs,
        # the node's means cover its last WINDOW pairs: those before the window are warm-up
        "warmup_pairs_in_means": max(0, min(WINDOW, _published(last)) - pairs),
        "receive_ms_mean": received,
        "publish_ms_mean": published,
        "stages_ms_mean": {"receive (per image)": receive, **stages},
        "inference_ms": inference,
        "overhead_ms_mean": overhead,
        "overhead_share": overhead / inference["mean"] if inference["mean"] > 0 else None,
    }
