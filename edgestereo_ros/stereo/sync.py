# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Left/right pairing by header stamp, the newest-pair handoff to the inference threads, and
the turns that keep their outputs in the order they took the pairs.

The exact policy behaves like message_filters' ExactTime as stereo_image_proc uses it; the
approximate one pairs a frame with the nearest partner within a tolerance. Once a pair
matches, older waiting frames can no longer match: they age out and are counted, as are
frames pushed out of a full queue. Nothing here imports ROS.
"""

from __future__ import annotations

import bisect
import threading
from contextlib import contextmanager
from typing import Any, Generic, Iterator, NamedTuple, TypeVar

__all__ = ["LEFT", "RIGHT", "StereoPair", "StereoSynchronizer", "LatestSlot", "InOrder"]

LEFT, RIGHT = 0, 1
T = TypeVar("T")


class StereoPair(NamedTuple):
    stamp_ns: int  # the left frame's stamp
    left: Any
    right: Any


class StereoSynchronizer:
    """Pairs frames from two streams; ``unmatched`` counts frames that never found a partner.

    Not thread-safe: call it from one thread (or under one lock).
    """

    def __init__(
        self, queue_size: int = 5, approximate: bool = False, tolerance_s: float = 0.0
    ) -> None:
        self._queues: tuple[list[tuple[int, Any]], list[tuple[int, Any]]] = ([], [])
        self._last_matched: list[int | None] = [None, None]
        self.unmatched = 0
        self.matched = 0
        self.configure(queue_size, approximate, tolerance_s)

    def configure(self, queue_size: int, approximate: bool, tolerance_s: float) -> None:
        """Change the policy; frames waiting beyond the new queue size age out."""
        if queue_size < 1:
            raise ValueError(f"queue_size must be >= 1, got {queue_size}")
        if tolerance_s < 0.0:
            raise ValueError(f"approximate_sync_tolerance_seconds must be >= 0, got {tolerance_s}")
        self.queue_size = queue_size
        self.approximate = approximate
        self.tolerance_ns = round(tolerance_s * 1e9) if approximate else 0
        for queue in self._queues:
            self._trim(queue)

    @property
    def pending(self) -> int:
        """Frames waiting for a partner (at most 2 x queue_size)."""
        return len(self._queues[LEFT]) + len(self._queues[RIGHT])

    def add_left(self, stamp_ns: int, frame: Any) -> StereoPair | None:
        return self.add(LEFT, stamp_ns, frame)

    def add_right(self, stamp_ns: int, frame: Any) -> StereoPair | None:
        return self.add(RIGHT, stamp_ns, frame)

    def add(self, side: int, stamp_ns: int, frame: Any) -> StereoPair | None:
        """Queue a frame of ``side``; returns the pair it completes, if any."""
        last = self._last_matched[side]
        if last is not None and stamp_ns <= last:
            self.unmatched += 1  # its partner, if it ever comes, was already given up
            return None
        other = self._queues[1 - side]
        index = self._partner(other, stamp_ns)
        if index is None:
            queue = self._queues[side]
            position = bisect.bisect_left(queue, stamp_ns, key=lambda entry: entry[0])
            if position < len(queue) and queue[position][0] == stamp_ns:
                queue[position] = (stamp_ns, frame)  # a repeated stamp replaces the waiting frame
                self.unmatched += 1
            else:
                queue.insert(position, (stamp_ns, frame))
                self._trim(queue)
            return None
        partner_ns, partner = other[index]
        self.unmatched += index + self._age_out(self._queues[side], stamp_ns)
        del other[: index + 1]
        self._last_matched[side], self._last_matched[1 - side] = stamp_ns, partner_ns
        self.matched += 1
        if side == LEFT:
            return StereoPair(stamp_ns, frame, partner)
        return StereoPair(partner_ns, partner, frame)

    def _partner(self, queue: list[tuple[int, Any]], stamp_ns: int) -> int | None:
        best, best_gap = None, self.tolerance_ns
        for index, (other_ns, _) in enumerate(queue):
            gap = abs(other_ns - stamp_ns)
            if gap <= best_gap:
                best, best_gap = index, gap
        return best

    @staticmethod
    def _age_out(queue: list[tuple[int, Any]], stamp_ns: int) -> int:
        older = bisect.bisect_left(queue, stamp_ns, key=lambda entry: entry[0])
        del queue[:older]
        return older

    def _trim(self, queue: list[tuple[int, Any]]) -> None:
        excess = len(queue) - self.queue_size
        if excess > 0:
            del queue[:excess]
            self.unmatched += excess


class LatestSlot(Generic[T]):
    """A one-item mailbox: ``put`` replaces an item not yet taken (``dropped`` counts those).

    Any number of consumers may ``take``; each taken item comes with its number, 0, 1, 2...
    in the order the items were taken, for ``InOrder``.
    """

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._item: T | None = None
        self._closed = False
        self._taken = 0
        self.dropped = 0

    def put(self, item: T) -> bool:
        """Hand over ``item``; True if it replaced one the consumer had not taken."""
        with self._condition:
            replaced = self._item is not None
            self.dropped += replaced
            self._item = item
            self._condition.notify()
            return replaced

    def take(self) -> tuple[int, T] | None:
        """Block until an item is there (returns its number and it) or the slot is
        closed (returns None)."""
        with self._condition:
            self._condition.wait_for(lambda: self._item is not None or self._closed)
            if self._closed:
                return None
            item, self._item = self._item, None
            number, self._taken = self._taken, self._taken + 1
            return number, item

    def close(self) -> int:
        """Wake every consumer with None; returns 1 if an item was never taken (it is dropped),
        else 0."""
        with self._condition:
            self._closed = True
            pending, self._item = int(self._item is not None), None
            self._condition.notify_all()
            return pending


class InOrder:
    """Turns by number: ``turn(n)`` waits until the turns 0 .. n - 1 have ended.

    The inference threads run pairs side by side but publish in the order they took them
    (``LatestSlot`` numbers), so that outputs leave the node in stamp order, as from one
    thread. Every number taken must have its turn, even when its pair failed.
    """

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._next = 0

    @contextmanager
    def turn(self, number: int) -> Iterator[None]:
        with self._condition:
            self._condition.wait_for(lambda: self._next == number)
        try:
            yield
        finally:
            with self._condition:
                self._next += 1
                self._condition.notify_all()
