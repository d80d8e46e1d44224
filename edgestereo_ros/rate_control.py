"""Holding a target output rate by lowering the network's cost: ``target_rate_hz`` (ROS-free).

The node's cost has two knobs: the inference scale (the network's work grows with its square)
and the camera refinement (a fixed cost on the camera's grid). ``operating_points`` orders
them from the weights' default down to the cheapest: the scale in steps of 0.05 to
``min_inference_scale`` with the refinement on, then the refinement off at the lowest scale.
``RateController`` steps down that ladder while the measured capacity cannot hold the target
and back up only when the next costlier point is predicted to hold it with headroom, so that
it does not oscillate between two points; it never goes above the default.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple, Optional

__all__ = ["OperatingPoint", "operating_points", "RateController", "SCALE_STEP"]

SCALE_STEP = 0.05
# the refinement's share of the predictor's time at the default point (docs/MODEL.md)
REFINEMENT_SHARE = 1.0 / 3.0


class OperatingPoint(NamedTuple):
    scale: float
    refine: bool

    def relative_cost(self, default: "OperatingPoint") -> float:
        """Predicted time relative to ``default``: the network's share scales with the squared
        scale, the refinement's stays."""
        refinement = REFINEMENT_SHARE if default.refine else 0.0
        network = (1.0 - refinement) * (self.scale / default.scale) ** 2
        return network + (refinement if self.refine else 0.0)


def operating_points(
    default_scale: float, min_scale: float, refinement: bool
) -> tuple[OperatingPoint, ...]:
    """The ladder from the default (first) to the cheapest point (last)."""
    if not 0.1 <= min_scale <= 1.0:
        raise ValueError(f"min_inference_scale must lie in [0.1, 1.0], got {min_scale}")
    scales = [default_scale]
    while scales[-1] - SCALE_STEP >= min_scale - 1e-9:
        scales.append(round(scales[-1] - SCALE_STEP, 4))
    points = [OperatingPoint(s, refinement) for s in scales]
    if refinement:
        points.append(OperatingPoint(scales[-1], False))
    return tuple(points)


class RateController:
    """Chooses the operating point from the inference times of the pairs processed.

    ``window`` pairs are measured at a point before any decision, and again after each change
    once ``settle`` pairs have passed (a new input size is traced on its first pair). It steps
    down while ``workers`` / mean time < target x (1 + ``hold_margin``), and up when the next
    costlier point's predicted capacity exceeds target x (1 + ``headroom``).
    """

    def __init__(
        self,
        target_hz: float,
        points: tuple[OperatingPoint, ...],
        workers: int = 1,
        window: int = 8,
        hold_margin: float = 0.05,
        headroom: float = 0.3,
        settle: int = 2,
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
        self._to_skip = 0
        self.changes = 0

    @property
    def point(self) -> OperatingPoint:
        return self.points[self.level]

    def capacity_hz(self) -> Optional[float]:
        """Pairs per second the workers can process at the current point (None until a full
        window is measured)."""
        if len(self._times_s) < (self._times_s.maxlen or 1):
            return None
        return self.workers / (sum(self._times_s) / len(self._times_s))

    def update(self, inference_ms: float) -> Optional[OperatingPoint]:
        """Record one pair's inference time; returns the new point when it changes."""
        if self._to_skip > 0:
            self._to_skip -= 1
            return None
        self._times_s.append(max(inference_ms, 1e-3) / 1e3)
        capacity = self.capacity_hz()
        if capacity is None:
            return None
        step = 0
        if capacity < self.target_hz * (1 + self.hold_margin) and self.level < len(self.points) - 1:
            step = 1
        elif self.level > 0:
            up = self.points[self.level - 1]
            default = self.points[0]
            ratio = self.point.relative_cost(default) / up.relative_cost(default)
            if capacity * ratio > self.target_hz * (1 + self.headroom):
                step = -1
        if step == 0:
            return None
        self.level += step
        self.changes += 1
        self._times_s.clear()
        self._to_skip = self.settle
        return self.point
