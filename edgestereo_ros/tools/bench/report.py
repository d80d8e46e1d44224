# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""What every bench report shares: the issue's targets, run statistics, table cells, and writing
DIR/NAME.md beside DIR/NAME.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["TARGETS", "RANDOM_INIT", "stats", "met", "cell", "write_report", "log"]

RANDOM_INIT = "random init (timing only)"
TARGETS = {
    "sgbm_ratio": 2.0,
    "matmul_share": 0.60,
    "rate_hz": 10.0,
    "latency_p95_ms": 150.0,
    "overhead_share": 0.10,
}


def stats(ms: list[float]) -> dict:
    """Median, p95, mean, min and count of some times in ms."""
    values = np.asarray(ms, dtype=np.float64)
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "mean": float(values.mean()),
        "min": float(values.min()),
        "n": len(ms),
    }


def met(ok: bool) -> str:
    return "met" if ok else "not met"


def cell(value: float | None, fmt: str) -> str:
    return "n/a" if value is None else format(value, fmt)


def write_report(out: Path, name: str, report: dict, markdown: str) -> tuple[Path, Path]:
    """DIR/NAME.json and DIR/NAME.md; returns their paths, markdown first."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    (out / f"{name}.md").write_text(markdown, encoding="utf-8")
    return out / f"{name}.md", out / f"{name}.json"


def log(message: str) -> None:
    print(message, flush=True)
