# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Holding a target output rate by lowering the network's cost: ``target_rate_hz`` (ROS-free).

The node's cost has three knobs: the step median (a fixed cost on the camera's grid, the
cheapest accuracy to give up), the inference scale (the network's work grows with its square)
and the camera refinement (a fixed cost on the camera's grid). ``operating_points`` orders
them from the weights' default down to the cheapest: the median off at the default scale, the
scale in steps of 0.05 to ``min_inference_scale`` with the refinement on, then the refinement
off at the lowest scale.
``RateController`` steps down that ladder while the measured capacity cannot hold the target
and back up only when the next costlier point is predicted to hold it with headroom, so that
it does not oscillate between two points; it never goes above the default.
"""

from __future__ import annotations

import statistics
from collections import deque
from typing import NamedTuple

__all__ = ["OperatingPoint", "operating_points", "RateController", "SCALE_STEP"]

SCALE_STEP = 0.05
# the refinement's share of the network's and refinement's time at the default point, and the
# step median's share of the whole (docs/MODEL.md, README "Speed")
REFINEMENT_SHARE = 1.0 / 3.0
MEDIAN_SHARE = 0.15


class OperatingPoint(NamedTuple):
    scale: float
    refine: bool
    median: bool = False

    def relative_cost(self, default: "OperatingPoint") -> float:
        """Predicted time relative to ``default``: the network's share scales with the squared
        scale, the refinement's and the median's stay."""
        median = MEDIAN_SHARE if default.median else 0.0
        refinement = (1.0 - median) * REFINEMENT_SHARE if default.refine else 0.0
        network = (1.0 - median - refinement) * (self.scale / default.scale) ** 2
        return network + (refinement if self.refine else 0.0) + (median if self.median else 0.0)


def operating_points(
    default_scale: float, min_scale: float, refinement: bool, median: bool = False
) -> tuple[OperatingPoint, ...]:
    """The ladder from the default (first) to the cheapest point (last)."""
    if not 0.1 <= min_scale <= 1.0:
        raise ValueError(f"min_inference_scale must lie in [0.1, 1.0], got {min_scale}")
    scales = [default_scale]
    while scales[-1] - SCALE_STEP >= min_scale - 1e-9:
        scales.append(round(scales[-1] - SCALE_STEP, 4))
    points = [OperatingPoint(default_scale, refinement, True)] if median else []
    points += [OperatingPoint(s, refinement) for s in scales]
    if refinement:
        points.append(OperatingPoint(scales[-1], False))
    return tuple(points)


class RateController:
    """Chooses the operating point from the inference times of the pairs processed.

    It decides once per ``window`` fresh pairs; after each change (and at the start) it first
    lets ``settle`` pairs pass, since a new input size is traced on its first pair.
    Capacity is ``workers`` / the window's median time. It steps down while the capacity is
    below target x (1 + ``hold_margin``), and up when the next costlier point's predicted
    capacity exceeds target x (1 + ``headroom``). After a step down it waits ``cooldown``
    windows before trying a step up, and doubles that wait (up to 64 windows) whenever a step up
    had to be taken back, so a load on the edge between two points settles instead of
    oscillating.
    """

    def __init__(
        self,
        target_hz: float,
        points: tuple[OperatingPoint, ...],
        workers: int = 1,
        window: int = 12,
        hold_margin: float = 0.05,
        headroom: float = 0.3,
        settle: int = 2,
        cooldown: int = 4,
    ) -> None:
        if target_hz <= 0:
            raise ValueError(f"target_rate_hz must be > 0 to control the rate, got {target_hz}")
        self.target_hz = target_hz
        self.points = points
        self.workers = workers
        self.hold_margin, self.headroom = hold_margin, headroom
        self.level = 0
        self._times_s: deque[float] = deque(maxlen=window)
        self.settle = settle
        self._to_skip = settle  # the first pairs trace the graph
        self._cooldown_windows = cooldown
        self._up_blocked = 0  # pairs before a step up may be tried
        self._last_step = 0
        self.changes = 0

    @property
    def point(self) -> OperatingPoint:
        return self.points[self.level]

    def capacity_hz(self) -> float | None:
        """Pairs per second the workers can process at the current point (None until a full
        window is measured)."""
        if len(self._times_s) < (self._times_s.maxlen or 1):
            return None
        return self.workers / statistics.median(self._times_s)

    def _step(self, capacity: float) -> int:
        """+1 (cheaper), -1 (costlier) or 0 for the measured ``capacity``."""
        if capacity < self.target_hz * (1 + self.hold_margin) and self.level < len(self.points) - 1:
            return 1
        if self.level == 0 or self._up_blocked > 0:
            return 0
        default = self.points[0]
        ratio = self.point.relative_cost(default) / self.points[self.level - 1].relative_cost(
            default
        )
        return -1 if capacity * ratio > self.target_hz * (1 + self.headroom) else 0

    def update(self, inference_ms: float) -> OperatingPoint | None:
        """Record one pair's inference time; returns the new point when it changes."""
        self._up_blocked = max(self._up_blocked - 1, 0)  # counted in pairs
        if self._to_skip > 0:
            self._to_skip -= 1
            return None
        self._times_s.append(max(inference_ms, 1e-3) / 1e3)
        capacity = self.capacity_hz()
        if capacity is None:
            return None
        self._times_s.clear()  # one decision per window of fresh pairs
        step = self._step(capacity)
        if step == 0:
            return None
        if step == 1:
            if self._last_step == -1:  # the last step up did not hold: wait longer next time
                self._cooldown_windows = min(self._cooldown_windows * 2, 64)
            self._up_blocked = self._cooldown_windows * (self._times_s.maxlen or 1)
        self._last_step = step
        self.level += step
        self.changes += 1
        self._to_skip = self.settle
        return self.point
