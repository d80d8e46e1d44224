"""How many pairs run through the network side by side, and on how many torch threads each.

The network is hundreds of small ops, which scale poorly over OpenMP threads and well over pairs: on
2 cores, 640x480, traced, two pairs side by side with one thread each gave 7.2-8.4 pairs/s against
2.5-5.0 for one pair at a time with two threads (``bench/workers.py``, docs/NODE.md, "Inference
workers"). The node's ``inference_workers`` and ``num_threads`` and ``edgestereo bag --workers`` and
``--threads`` use these defaults. Nothing here imports ROS.
"""

from __future__ import annotations

import os

__all__ = [
    "MAX_AUTO_WORKERS",
    "usable_cores",
    "default_workers",
    "default_threads",
    "describe_workers",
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
    every core, each parallel region waits for whichever thread was preempted (on 2 cores under
    a 30 Hz feed: 13.0-13.5 Hz with 1 thread, 13.7 with 2). A worker with one thread has no
    parallel region to wait on."""
    cores = usable_cores()
    return max(1, cores - 1) if workers == 1 else max(1, cores // workers)


def describe_workers(workers: int, threads: int) -> str:
    """``2 inference workers of 1 thread``: the node's startup line and the e2e report."""
    return (
        f"{workers} inference worker{'s' if workers > 1 else ''} of {threads} "
        f"thread{'s' if threads > 1 else ''}"
    )
