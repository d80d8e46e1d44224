# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Pairing policies and the newest-pair handoff, without ROS."""

import subprocess
import sys
import threading
import time

import pytest

from edgestereo_ros.stereo.sync import LEFT, RIGHT, InOrder, LatestSlot, StereoSynchronizer

MS = 1_000_000


def test_exact_pairs_in_either_arrival_order():
    sync = StereoSynchronizer(queue_size=5)
    assert sync.add_left(100 * MS, "l0") is None
    pair = sync.add_right(100 * MS, "r0")
    assert pair == (100 * MS, "l0", "r0")
    assert sync.add_right(133 * MS, "r1") is None
    assert sync.add_left(133 * MS, "l1") == (133 * MS, "l1", "r1")
    assert (sync.matched, sync.unmatched, sync.pending) == (2, 0, 0)


def test_exact_ignores_jittered_stamps_and_counts_them():
    sync = StereoSynchronizer(queue_size=2)
    for i in range(3):
        sync.add_left(i * 100 * MS, f"l{i}")
        sync.add_right(i * 100 * MS + MS, f"r{i}")
    assert sync.matched == 0
    assert sync.unmatched == 2  # one frame per side pushed out of a queue of 2
    assert sync.pending == 4


def test_a_match_ages_out_older_waiting_frames():
    sync = StereoSynchronizer(queue_size=5)
    sync.add_left(1 * MS, "l1")  # its right frame was lost
    sync.add_right(2 * MS, "r2")  # its left frame was lost
    sync.add_left(3 * MS, "l3")
    assert sync.add_right(3 * MS, "r3") == (3 * MS, "l3", "r3")
    assert sync.unmatched == 2
    assert sync.pending == 0


def test_late_frame_is_counted_not_queued():
    sync = StereoSynchronizer()
    sync.add_left(10 * MS, "l")
    sync.add_right(10 * MS, "r")
    assert sync.add_right(5 * MS, "late") is None
    assert (sync.unmatched, sync.pending) == (1, 0)


def test_approximate_pairs_jittered_stamps_with_their_nearest_partner():
    sync = StereoSynchronizer(queue_size=5, approximate=True, tolerance_s=0.004)
    jitter = [3, -2, 1, -4, 0]
    pairs = []
    for i, j in enumerate(jitter):
        stamp = 1000 * MS + i * 33 * MS
        pairs.append(sync.add_left(stamp, i))
        pairs.append(sync.add_right(stamp + j * MS, i))
    matched = [p for p in pairs if p is not None]
    assert [(p.left, p.right) for p in matched] == [(i, i) for i in range(5)]
    assert [p.stamp_ns for p in matched] == [1000 * MS + i * 33 * MS for i in range(5)]
    assert sync.unmatched == 0


def test_approximate_refuses_gaps_over_the_tolerance():
    sync = StereoSynchronizer(approximate=True, tolerance_s=0.004)
    sync.add_left(0, "l")
    assert sync.add_right(5 * MS, "r") is None


def test_repeated_stamp_replaces_the_waiting_frame():
    sync = StereoSynchronizer()
    sync.add_left(MS, "old")
    sync.add_left(MS, "new")
    assert sync.add_right(MS, "r").left == "new"
    assert sync.unmatched == 1


def test_configure_shrinks_the_queues_and_validates():
    sync = StereoSynchronizer(queue_size=5)
    for i in range(5):
        sync.add(LEFT, i * MS, i)
    sync.configure(2, approximate=False, tolerance_s=0.0)
    assert (sync.pending, sync.unmatched) == (2, 3)
    with pytest.raises(ValueError, match="queue_size"):
        sync.configure(0, False, 0.0)
    with pytest.raises(ValueError, match="approximate_sync_tolerance_seconds"):
        StereoSynchronizer(approximate=True, tolerance_s=-1.0)
    assert sync.add(RIGHT, 4 * MS, "r") == (4 * MS, 4, "r")


def test_latest_slot_keeps_only_the_newest_item():
    slot = LatestSlot()
    assert slot.put(1) is False
    assert slot.put(2) is True
    assert slot.put(3) is True
    assert slot.take() == (0, 3)
    assert slot.dropped == 2
    slot.put(4)
    assert slot.take() == (1, 4)  # numbered in the order taken


def test_latest_slot_take_blocks_until_put_or_close():
    slot = LatestSlot()
    taken = []

    def consume():
        taken.append(slot.take())
        taken.append(slot.take())

    consumer = threading.Thread(target=consume)
    consumer.start()
    slot.put("a")
    deadline = time.monotonic() + 10
    while not taken and time.monotonic() < deadline:
        time.sleep(0.01)
    consumer.join(timeout=0.1)
    assert consumer.is_alive() and taken == [(0, "a")]  # the second take waits
    slot.close()
    consumer.join(timeout=10)
    assert taken == [(0, "a"), None]


def test_in_order_turns_follow_the_numbers_whatever_order_the_threads_arrive_in():
    order = InOrder()
    ended: list[int] = []
    started = threading.Barrier(4)

    def worker(number: int, delay_s: float, fail: bool) -> None:
        started.wait()
        time.sleep(delay_s)
        try:
            with order.turn(number):
                ended.append(-number if fail else number)
                if fail:
                    raise RuntimeError("a failed pair still passes its turn")
        except RuntimeError:
            pass

    # number 3 arrives first, 0 last; number 1 fails inside its turn
    threads = [
        threading.Thread(target=worker, args=(n, d, n == 1))
        for n, d in ((0, 0.3), (1, 0.2), (2, 0.1), (3, 0.0))
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=10)
    assert not any(thread.is_alive() for thread in threads)
    assert ended == [0, -1, 2, 3]


def test_in_order_turn_waits_for_the_earlier_number():
    order = InOrder()
    entered = threading.Event()

    def second() -> None:
        with order.turn(1):
            entered.set()

    thread = threading.Thread(target=second)
    thread.start()
    assert not entered.wait(0.3)  # turn 0 has not ended
    with order.turn(0):
        pass
    assert entered.wait(10)
    thread.join(timeout=10)


def test_sync_does_not_import_ros():
    code = "import sys, edgestereo_ros.stereo.sync; sys.exit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
