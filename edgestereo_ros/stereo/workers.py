# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""How many pairs run through the network side by side, and on how many torch threads each.

The network is hundreds of small ops, which scale poorly over OpenMP threads and well over pairs,
so the defaults run one pair per core on one thread each (measured in docs/NODE.md, "Inference
workers"). The node's ``inference_workers`` and ``num_threads`` and ``edgestereo bag --workers``
and ``--threads`` use these defaults. Nothing here imports ROS.
"""

from __future__ import annotations

import ctypes
import os

__all__ = [
    "MAX_AUTO_WORKERS",
    "usable_cores",
    "default_workers",
    "default_threads",
    "describe_workers",
    "name_os_thread",
]

MAX_AUTO_WORKERS = 4  # where the automatic choice stops: each worker holds its own activations


def usable_cores() -> int:
    return len(os.sched_getaffinity(0))


def default_workers() -> int:
    """One worker per usable core, at most ``MAX_AUTO_WORKERS``."""
    return min(MAX_AUTO_WORKERS, usable_cores())


def default_threads(workers: int) -> int:
    """The usable cores shared among ``workers``, at least 1. A single worker gets one fewer than
    the cores, leaving one to DDS, the executor and the camera driver: when OpenMP threads fill
    every core, each parallel region waits for whichever thread was preempted."""
    cores = usable_cores()
    return max(1, cores - 1) if workers == 1 else max(1, cores // workers)


def describe_workers(workers: int, threads: int) -> str:
    """``2 inference workers of 1 thread``: the node's startup line and the e2e report."""
    return (
        f"{workers} inference worker{'s' if workers > 1 else ''} of {threads} "
        f"thread{'s' if threads > 1 else ''}"
    )


PR_SET_NAME = 15  # prctl(2)


def name_os_thread(name: str) -> None:
    """Name the calling thread for the kernel too (at most 15 bytes), as top, ps and
    /proc/PID/task/TID/comm show it: Python 3.11 names its threads for Python alone."""
    # the process's own symbols hold libc's prctl: no library search (a subprocess) per worker
    prctl = getattr(ctypes.CDLL(None), "prctl", None)
    if prctl is not None:
        prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)
