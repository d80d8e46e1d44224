# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Who used the CPU in the node's process: per-thread CPU time from /proc, the node's executor
and inference threads found from outside, and each role's share of a core over a window.

The executor spins on the process's main thread (``spin_node``: tid == pid). Each inference
thread names itself ``edgestereo-infN`` for the kernel (``stereo.workers.name_os_thread``).
"""

from __future__ import annotations

import os

__all__ = ["WORKER_NAME", "thread_cpu_seconds", "thread_names", "node_threads", "cpu_shares"]

WORKER_NAME = "edgestereo-inf"  # as the node names them for the kernel


def _stat_fields(pid: int, tid: int) -> list[str] | None:
    """/proc/PID/task/TID/stat's fields from field 3 (state) on; None once the thread ended."""
    try:
        with open(f"/proc/{pid}/task/{tid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()  # after the name, which may hold spaces
    except OSError:
        return None


def _tids(pid: int) -> list[int]:
    try:
        return sorted(int(tid) for tid in os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return []


def thread_cpu_seconds(pid: int) -> dict[int, float]:
    """CPU seconds (user + system) each thread of process ``pid`` has used so far, from /proc;
    {} where there is none."""
    ticks = os.sysconf("SC_CLK_TCK")
    seconds = {}
    for tid in _tids(pid):
        fields = _stat_fields(pid, tid)
        if fields is not None:  # utime, stime: fields 14 and 15 of stat
            seconds[tid] = (int(fields[11]) + int(fields[12])) / ticks
    return seconds


def thread_names(pid: int) -> dict[int, str]:
    """Each thread's kernel name (``comm``) in process ``pid``."""
    names = {}
    for tid in _tids(pid):
        try:
            with open(f"/proc/{pid}/task/{tid}/comm", encoding="utf-8", errors="replace") as f:
                names[tid] = f.read().strip()
        except OSError:
            continue
    return names


def node_threads(pid: int) -> dict[str, list[int]]:
    """The node's ``executor`` thread and its ``inference workers``, by thread id."""
    names = thread_names(pid)
    workers = sorted(tid for tid, name in names.items() if name.startswith(WORKER_NAME))
    return {"executor": [pid], "inference workers": workers}


def cpu_shares(start: dict, end: dict, seconds: float, roles: dict[str, list[int]]) -> dict | None:
    """Share of one core each role's threads used in the window: the node's ``roles`` (thread
    ids), its other threads (DDS, logging, OpenMP), and the bench process feeding it; ``start``
    and ``end`` hold ``thread_cpu_seconds`` of the ``node`` and the ``bench``."""
    if not start["node"] or not end["node"]:
        return None

    def used(process: str, tids) -> float:
        return (
            sum(end[process].get(tid, 0.0) - start[process].get(tid, 0.0) for tid in tids) / seconds
        )

    named = {tid for tids in roles.values() for tid in tids}
    shares = {role: used("node", tids) for role, tids in roles.items()}
    shares["other node threads"] = used("node", set(end["node"]) - named)
    shares["bench process (feeder)"] = used("bench", end["bench"])
    shares["per inference worker"] = [
        used("node", [tid]) for tid in roles.get("inference workers", [])
    ]
    return shares
