# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The machine a timing was taken on, and how fast it multiplies matrices: what a bench table
needs beside it."""

from __future__ import annotations

import os
import platform
import time
from datetime import datetime, timezone

import numpy as np

__all__ = ["machine_info", "machine_line", "matmul_gflops"]


def _cpu_model() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            return next(
                (line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")),
                cpu,
            )
    except OSError:
        return cpu


def machine_info(threads: int) -> dict:
    """CPU, core counts and library versions: what a timing needs beside it."""
    import cv2
    import torch

    return {
        "cpu_model": _cpu_model(),
        "logical_cores": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)),
        "torch_threads": threads,
        "torch": torch.__version__,
        "opencv": cv2.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "load_average_1min": os.getloadavg()[0],
    }


def machine_line(machine: dict) -> str:
    """``machine_info`` as the sentence above a table."""
    return (
        f"{machine['cpu_model']}, {machine['usable_cores']} usable of {machine['logical_cores']} "
        f"logical cores, {machine['torch_threads']} threads; torch {machine['torch']}, OpenCV "
        f"{machine['opencv']}; load average {machine['load_average_1min']:.2f} at the start; "
        f"{machine['date']}"
    )


def matmul_gflops(n: int = 2048, repeats: int = 10) -> float:
    """GFLOP/s of an n x n float32 torch.mm (2 n^3 FLOP) on torch's current threads, median run."""
    import torch

    a, b, out = torch.randn(n, n), torch.randn(n, n), torch.empty(n, n)
    torch.mm(a, b, out=out)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b, out=out)
        times.append(time.perf_counter() - start)
    return 2.0 * n**3 / float(np.median(times)) / 1e9
