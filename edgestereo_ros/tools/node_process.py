# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The node as a child process, as the demo, ``edgestereo bench --e2e`` and the soak run it:
``python -m edgestereo_ros.ros.node --ros-args ...`` with its output in a log file, waited for
until it is ready, stopped with SIGINT (its clean shutdown).

Light (no torch, no rclpy, no bench), so that the demo imports it without the bench.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

if TYPE_CHECKING:  # only read here: importing it would bring in torch
    from ..stereo.options import PredictorOptions

__all__ = [
    "READY",
    "node_command",
    "predictor_parameters",
    "start_node_process",
    "stop_node_process",
    "wait_for_node",
    "wait_until_ready",
    "running_node",
    "log_tail",
]

READY = "ready:"  # the node's log line once it subscribed and started its inference threads


def predictor_parameters(options: PredictorOptions) -> list[str]:
    """``options`` as the node's ``-p name:=value`` arguments (weights, backend,
    inference_scale, camera_refinement, step_median, step_median_weighting, num_threads,
    inference_workers)."""
    values = {
        "backend": options.backend,
        "inference_scale": float(options.inference_scale or 0.0),
        "camera_refinement": str(options.camera_refinement).lower(),
        "step_median": str(options.step_median).lower(),
        "step_median_weighting": options.step_median_weighting,
        "num_threads": options.threads or 0,
        "inference_workers": options.workers or 0,
    }
    if options.weights:  # rcl cannot parse an empty override; '' is the default anyway
        values = {"weights": options.weights, **values}
    return [arg for name, value in values.items() for arg in ("-p", f"{name}:={value}")]


def node_command(ros_args: list[str]) -> list[str]:
    """The command line of the node (``edgestereo_node``) with ``ros_args`` after --ros-args."""
    return [sys.executable, "-m", "edgestereo_ros.ros.node", "--ros-args", *ros_args]


def start_node_process(command: list[str], log_path: Path) -> subprocess.Popen:
    """``command`` as a child process, its stdout and stderr in ``log_path``."""
    with open(log_path, "wb") as log_file:
        return subprocess.Popen(
            command,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
            stdout=log_file,
            stderr=subprocess.STDOUT,
        )


def stop_node_process(child: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """SIGINT, the node's clean shutdown; killed if it has not ended after ``timeout_s``."""
    if child.poll() is None:
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


@contextmanager
def running_node(command: list[str], log_path: Path) -> Iterator[subprocess.Popen]:
    """``start_node_process``, stopped on leaving the block."""
    child = start_node_process(command, log_path)
    try:
        yield child
    finally:
        stop_node_process(child)


def log_tail(path: Path, lines: int = 20) -> str:
    """The last ``lines`` lines of the log file, '' where there is none."""
    if not path.is_file():
        return ""
    return "\n".join(path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])


def wait_for_node(
    child: subprocess.Popen,
    log_path: Path,
    predicate: Callable[[], object],
    timeout_s: float,
    what: str,
) -> None:
    """Wait until ``predicate()``; RuntimeError with the node's log tail if the node exits or
    the wait times out (``what`` says what was awaited)."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if child.poll() is not None:
            raise RuntimeError(
                f"the node exited with code {child.returncode} while {what}; its log "
                f"ends:\n{log_tail(log_path)}"
            )
        if time.monotonic() > deadline:
            raise RuntimeError(
                f"timed out after {timeout_s:.0f} s {what}; the node's log ends:\n"
                f"{log_tail(log_path)}"
            )
        time.sleep(0.02)


def wait_until_ready(child: subprocess.Popen, log_path: Path, timeout_s: float) -> None:
    """Wait for the node's ``ready:`` line: it has subscribed and its inference threads run."""

    def ready() -> bool:
        return log_path.is_file() and READY in log_path.read_text(errors="replace")

    wait_for_node(child, log_path, ready, timeout_s, "waiting for the node to be ready")
