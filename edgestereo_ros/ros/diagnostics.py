# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Rates, timings and counters of the node, reported as one DiagnosticStatus about once a second.

Rates are taken over the wall-clock time between two reports; latencies arrive already
measured on the node's clock (simulated time under ``use_sim_time``).
"""

from __future__ import annotations

import threading
from collections import deque
from typing import NamedTuple, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

__all__ = ["Snapshot", "NodeStats", "StageTimes", "DiagnosticsReporter", "Throttle"]

WINDOW = 100  # inferences the timing statistics cover


class Snapshot(NamedTuple):
    left_frames: int
    right_frames: int
    pairs: int
    published: int
    dropped: int
    unmatched: int
    rejected: int
    last_rejection: str
    inference_ms: tuple[float, ...]
    latency_ms: tuple[float, ...]
    inference_size: tuple[int, int] | None
    processed: int = 0  # pairs the network ran on
    idle: int = 0  # pairs matched while nobody subscribed to an output, not run


class NodeStats:
    """Thread-safe counters fed by the receiving callbacks and the inference threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frames = [0, 0]
        self._pairs = self._published = self._rejected = self._processed = self._idle = 0
        self._last_rejection = ""
        self._inference_ms: deque[float] = deque(maxlen=WINDOW)
        self._latency_ms: deque[float] = deque(maxlen=WINDOW)
        self._inference_size: tuple[int, int] | None = None

    def frame(self, side: int) -> None:
        with self._lock:
            self._frames[side] += 1

    def pair(self) -> None:
        with self._lock:
            self._pairs += 1

    def processed(self) -> None:
        with self._lock:
            self._processed += 1

    def idle(self) -> None:
        with self._lock:
            self._idle += 1

    def rejected(self, reason: str) -> None:
        with self._lock:
            self._rejected += 1
            self._last_rejection = reason

    def published(
        self, inference_ms: float, latency_ms: float, inference_size: tuple[int, int]
    ) -> None:
        with self._lock:
            self._published += 1
            self._inference_ms.append(inference_ms)
            self._latency_ms.append(latency_ms)
            self._inference_size = inference_size

    def snapshot(self, dropped: int, unmatched: int) -> Snapshot:
        with self._lock:
            return Snapshot(
                self._frames[0],
                self._frames[1],
                self._pairs,
                self._published,
                dropped,
                unmatched,
                self._rejected,
                self._last_rejection,
                tuple(self._inference_ms),
                tuple(self._latency_ms),
                self._inference_size,
                self._processed,
                self._idle,
            )


class StageTimes:
    """Thread-safe times of the node's stages (receive, decode, rectify, inference, build,
    depth/points2, publish) over the last ``WINDOW`` pairs each: the seam benchmarks read
    through ``/diagnostics`` instead of timing the node from outside."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._ms: dict[str, deque[float]] = {}

    def add(self, stage: str, ms: float) -> None:
        with self._lock:
            self._ms.setdefault(stage, deque(maxlen=WINDOW)).append(ms)

    def mean(self, stage: str) -> str:
        """The stage's mean in ms as /diagnostics shows it; 'n/a' before its first pair."""
        with self._lock:
            return _ms(tuple(self._ms.get(stage, ())))


def _ms(values: Sequence[float], percentile: float | None = None) -> str:
    if not values:
        return "n/a"
    return f"{np.percentile(values, percentile) if percentile is not None else np.mean(values):.1f}"


class DiagnosticsReporter:
    """Builds the status ``edgestereo: <node name>``; rates and levels cover the
    time since the last one."""

    def __init__(
        self, node_name: str, hardware_id: str, model: str, threads: int, workers: int = 1
    ) -> None:
        self.name = f"edgestereo: {node_name}"
        self.hardware_id = hardware_id
        self.model = model
        self.threads = threads
        self.workers = workers
        self._previous: Snapshot | None = None
        self._previous_s = 0.0

    def status(
        self,
        snap: Snapshot,
        now_s: float,
        warnings: Sequence[str] = (),
        extra: Sequence[tuple[str, str]] = (),
        lifecycle_state: str | None = None,
    ) -> DiagnosticStatus:
        """``warnings`` from the node (camera_info missing...) raise the level to WARN; a
        managed node's ``lifecycle_state`` other than active leads the message."""
        previous = self._previous or Snapshot(0, 0, 0, 0, 0, 0, 0, "", (), (), None)
        elapsed = now_s - self._previous_s if self._previous is not None else 0.0
        self._previous, self._previous_s = snap, now_s

        rejected = snap.rejected - previous.rejected
        unmatched = snap.unmatched - previous.unmatched
        published = snap.published - previous.published
        problems = list(warnings)
        level = DiagnosticStatus.OK
        if rejected:
            problems.insert(0, f"{rejected} inputs rejected, last: {snap.last_rejection}")
            level = DiagnosticStatus.ERROR if published == 0 else DiagnosticStatus.WARN
        if unmatched:
            problems.append(
                f"{unmatched} frames found no partner (check the stamps of left and right, or "
                "approximate_sync)"
            )
        if problems and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
        idle = ["idle (no subscribers)"] if snap.idle > previous.idle and published == 0 else []
        if lifecycle_state not in (None, "active"):
            idle = [f"{lifecycle_state} (lifecycle): not processing"]
        if not problems and not idle:
            problems.append("ok" if snap.pairs else "waiting for stereo pairs")

        def rate(count: int, before: int) -> str:
            return f"{(count - before) / elapsed:.2f}" if elapsed > 0 else "n/a"

        size = (
            f"{snap.inference_size[1]}x{snap.inference_size[0]}" if snap.inference_size else "n/a"
        )
        values = [
            ("input rate Hz", rate(snap.pairs, previous.pairs)),
            ("output rate Hz", rate(snap.published, previous.published)),
            ("inference ms mean", _ms(snap.inference_ms)),
            ("inference ms p95", _ms(snap.inference_ms, 95)),
            ("latency ms p95", _ms(snap.latency_ms, 95)),
            ("dropped pairs", str(snap.dropped)),
            ("unmatched frames", str(snap.unmatched)),
            ("rejected inputs", str(snap.rejected)),
            ("model", self.model),
            ("inference size", size),
            ("threads", str(self.threads)),
            ("inference workers", str(self.workers)),
            ("left frames", str(snap.left_frames)),
            ("right frames", str(snap.right_frames)),
            ("pairs matched", str(snap.pairs)),
            ("pairs published", str(snap.published)),
            ("processed pairs", str(snap.processed)),
            ("idle pairs (no subscribers)", str(snap.idle)),
            *([("lifecycle state", lifecycle_state)] if lifecycle_state else []),
            *extra,
        ]
        return DiagnosticStatus(
            level=level,
            name=self.name,
            message="; ".join(idle + problems),
            hardware_id=self.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in values],
        )


class Throttle:
    """At most one log line per key every ``period_s``; counts the lines it held back."""

    def __init__(self, period_s: float = 5.0) -> None:
        self.period_s = period_s
        self._lock = threading.Lock()
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def ready(self, key: str, now_s: float) -> int | None:
        """None to stay quiet, else how many lines were held back since the last one."""
        with self._lock:
            if now_s - self._last.get(key, -self.period_s) < self.period_s:
                self._held[key] = self._held.get(key, 0) + 1
                return None
            self._last[key] = now_s
            return self._held.pop(key, 0)
