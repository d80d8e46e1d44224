# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench --soak MINUTES``: the real node for minutes at 30 Hz, with malformed
messages mixed in and one input outage, as a robot's stack would meet them.

The node runs as its own process (``edgestereo_node``) on an isolated DDS domain. The peer
sends the Motorcycle pair at ``rate_hz``; every ``malformed_every``-th pair carries a left image
that is broken in one of five ways (truncated data, an unsupported encoding, a row step too
small, an empty image, a size that differs from the right view); halfway through, the input
stops for ``outage_s`` seconds. The report: outputs per minute, the node's resident memory at
the first and the last minute, malformed images sent against the node's rejected-input count,
and how long the first output took after the outage.
"""

from __future__ import annotations

import argparse
import array
import copy
import tempfile
import threading
import time
from pathlib import Path

from ...stereo.options import PredictorOptions
from ..node_process import node_command, predictor_parameters, running_node, wait_for_node
from .harness import PairFeeder, isolated_dds, node_weights, spinning_peer

__all__ = [
    "SoakFeeder",
    "add_arguments",
    "soak",
    "soak_markdown",
    "MALFORMED_KINDS",
    "resident_mb",
]

MALFORMED_KINDS = ("truncated", "encoding", "step", "empty", "size")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--soak MINUTES``; the soak also takes ``--rate``, ``--e2e-size``, ``--weights`` and
    ``--threads``."""
    parser.add_argument_group("soak").add_argument(
        "--soak",
        type=float,
        metavar="MINUTES",
        help="run the real node for MINUTES at --rate with malformed messages mixed in and one "
        "input outage; report outputs per minute, memory, rejections and recovery (writes "
        "DIR/soak.md and DIR/soak.json)",
    )


def resident_mb(pid: int) -> float:
    """The process's resident set (VmRSS) in MiB, from /proc."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"/proc/{pid}/status has no VmRSS line")


def _malformed(image, kind: str):
    """A copy of the sensor_msgs/Image ``image`` broken as ``kind``."""
    bad = copy.deepcopy(image)
    if kind == "truncated":
        bad.data = bad.data[: len(bad.data) // 2]
    elif kind == "encoding":
        bad.encoding = "32SC4"
    elif kind == "step":
        bad.step = bad.width
    elif kind == "empty":
        bad.height = bad.width = bad.step = 0
        bad.data = bad.data[:0]
    else:  # size: a narrower image than the right view
        width = bad.width // 2
        rows = (bytes(bad.data[r * bad.step : r * bad.step + 3 * width]) for r in range(bad.height))
        bad.data = array.array("B", b"".join(rows))
        bad.width, bad.step = width, 3 * width
    return bad


class SoakFeeder(PairFeeder):
    """PairFeeder that breaks every ``malformed_every``-th left image and can pause."""

    def __init__(self, context, size: tuple[int, int], rate_hz: float, malformed_every: int):
        super().__init__(context, size, "reliable", rate_hz)
        self.malformed_every = malformed_every
        self.malformed_sent = 0
        self.paused = threading.Event()
        self._count = 0
        left_publisher, left_image = self.messages[0]
        self._bad = [(left_publisher, _malformed(left_image, k)) for k in MALFORMED_KINDS]

    def next_messages(self) -> list:
        if self.paused.is_set():
            return []
        self._count += 1
        if self._count % self.malformed_every:
            return self.messages
        bad = self._bad[self.malformed_sent % len(self._bad)]
        self.malformed_sent += 1
        return [bad, *self.messages[1:]]


def soak(
    minutes: float,
    rate_hz: float = 30.0,
    size: tuple[int, int] = (640, 480),
    weights: Path | None = None,
    threads: int = 0,
    malformed_every: int = 10,
    outage_s: float = 10.0,
    log=print,
) -> dict:
    """Run the soak and return its report (see the module docstring)."""
    if minutes <= 0 or rate_hz <= 0 or malformed_every < 2 or outage_s < 0:
        raise ValueError(
            "--soak MINUTES and --rate must be > 0, malformed_every >= 2, outage_s >= 0; got "
            f"{minutes}, {rate_hz}, {malformed_every}, {outage_s}"
        )
    with isolated_dds() as domain, tempfile.TemporaryDirectory(prefix="edgestereo_soak_") as tmp:
        weights_param, label = node_weights(weights, Path(tmp))
        options = PredictorOptions(weights_param, threads=threads or None)
        log_path = Path(tmp) / "node.log"

        def make_peer(context) -> SoakFeeder:
            return SoakFeeder(context, size, rate_hz, malformed_every)

        command = node_command(predictor_parameters(options))
        with running_node(command, log_path) as child, spinning_peer(domain, make_peer) as peer:
            report = _run(peer, child, log_path, minutes, outage_s, log)
        report.update(weights=label, rate_hz=rate_hz, size=list(size), exit_code=child.returncode)
    return report


def _run(peer: SoakFeeder, child, log_path: Path, minutes: float, outage_s: float, log) -> dict:
    def wait(predicate, timeout_s: float, what: str) -> None:
        wait_for_node(child, log_path, predicate, timeout_s, what)

    wait(peer.connected, 180.0, "waiting for the node to start and match the soak's topics")
    peer.start()
    wait(lambda: peer.outputs, 120.0, "waiting for the first disparity")
    start = time.monotonic()
    outage_at = start + 60.0 * minutes / 2
    outage = {}
    per_minute: list[dict] = []
    counted = 0  # outputs up to the last minute
    minute_end = start + 60.0
    while (now := time.monotonic()) < start + 60.0 * minutes:
        if not outage and now >= outage_at:
            outage = _outage(peer, outage_s)
        if now >= minute_end:
            per_minute.append(_minute(peer, child.pid, len(per_minute) + 1, counted))
            counted += per_minute[-1]["outputs"]
            log(f"soak: minute {len(per_minute)}: {per_minute[-1]}")
            minute_end += 60.0
        time.sleep(0.05)
    if not per_minute or minute_end - 60.0 < time.monotonic() - 1.0:  # a last partial minute
        per_minute.append(_minute(peer, child.pid, len(per_minute) + 1, counted))
    peer.stop()
    deadline = time.monotonic() + 15.0  # the last malformed images reach a report
    while time.monotonic() < deadline and not (peer.reports and _settled(peer)):
        time.sleep(0.1)
    last = peer.reports[-1] if peer.reports else {}
    return {
        "minutes": minutes,
        "per_minute": per_minute,
        "rss_start_mb": per_minute[0]["rss_mb"],
        "rss_end_mb": per_minute[-1]["rss_mb"],
        "pairs_sent": len(peer.sent),
        "malformed_sent": peer.malformed_sent,
        "rejected_inputs": int(last.get("rejected inputs", -1)),
        "left_frames_received": int(last.get("left frames", -1)),
        "pairs_published": int(last.get("pairs published", -1)),
        "dropped_pairs": int(last.get("dropped pairs", -1)),
        "outage": outage,
    }


def _outage(peer: SoakFeeder, seconds: float) -> dict:
    """Stop the input for ``seconds``; the time from the resume to the first new output."""
    peer.paused.set()
    time.sleep(seconds)
    resumed_ns = time.time_ns()
    peer.paused.clear()
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        after = [received for stamp, received in peer.outputs if stamp >= resumed_ns]
        if after:
            return {"seconds": seconds, "recovery_s": (after[0] - resumed_ns) / 1e9}
        time.sleep(0.01)
    return {"seconds": seconds, "recovery_s": None}


def _minute(peer: SoakFeeder, pid: int, number: int, counted: int) -> dict:
    """Minute ``number``: outputs since ``counted``, the node's RSS, its rejected-input count."""
    rejected = peer.reports[-1].get("rejected inputs", "n/a") if peer.reports else "n/a"
    return {
        "minute": number,
        "outputs": len(peer.outputs) - counted,
        "rss_mb": round(resident_mb(pid), 1),
        "rejected": rejected,
    }


def _settled(peer: SoakFeeder) -> bool:
    """Whether the node's last report counts every malformed image sent."""
    return int(peer.reports[-1].get("rejected inputs", 0)) >= peer.malformed_sent


def soak_markdown(report: dict) -> str:
    """The soak report as a markdown table and summary."""
    lines = [
        f"Soak: {report['minutes']:g} min at {report['rate_hz']:g} Hz, "
        f"{report['size'][0]}x{report['size'][1]} rgb8, weights {report['weights']}",
        "",
        "| minute | outputs | node RSS (MiB) | rejected inputs (total) |",
        "|---:|---:|---:|---:|",
    ]
    for m in report["per_minute"]:
        lines.append(f"| {m['minute']} | {m['outputs']} | {m['rss_mb']:.1f} | {m['rejected']} |")
    outage = report["outage"]
    recovery = outage.get("recovery_s")
    lines += [
        "",
        f"- RSS {report['rss_start_mb']:.1f} MiB at minute 1, {report['rss_end_mb']:.1f} MiB at "
        "the end",
        f"- malformed left images sent {report['malformed_sent']}, rejected inputs counted "
        f"{report['rejected_inputs']}",
        f"- pairs sent {report['pairs_sent']} (left frames the node received: "
        f"{report['left_frames_received']}), published {report['pairs_published']}, dropped "
        f"{report['dropped_pairs']} (the newest pair replaced them)",
        "- outage: "
        + (
            f"{outage['seconds']:g} s without input; first output {recovery:.2f} s after it ended"
            if outage and recovery is not None
            else f"{outage}"
        ),
        f"- node exit code {report['exit_code']}",
    ]
    return "\n".join(lines)
