# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""QoS of the node's inputs and outputs, and the Fast DDS profile for large images.

``auto`` subscribes the way rosbag2 records: reliable when every publisher of the topic is
reliable, best effort otherwise (a best-effort reader matches every writer), and transient
local only when every publisher is; the node re-evaluates it as publishers come and go.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

__all__ = [
    "INPUT_QOS_MODES",
    "PROFILE_FILE",
    "input_qos",
    "output_qos",
    "describe",
    "fastdds_profile_path",
]

INPUT_QOS_MODES = ("auto", "sensor_data", "reliable", "system_default")
PROFILE_FILE = "fastdds_large_images.xml"


def input_qos(mode: str, depth: int, publishers: Iterable = ()) -> QoSProfile:
    """Keep-last ``depth`` QoS for an input topic; ``publishers``
    (TopicEndpointInfo) drive ``auto``."""
    if mode == "auto":
        offered = [info.qos_profile for info in publishers]
        all_reliable = bool(offered) and all(
            q.reliability == ReliabilityPolicy.RELIABLE for q in offered
        )
        all_latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
        )
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE
            if all_reliable
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL
            if all_latched
            else DurabilityPolicy.VOLATILE,
        )
    if mode == "sensor_data":
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=qos_profile_sensor_data.reliability,
            durability=qos_profile_sensor_data.durability,
        )
    if mode == "reliable":
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
    if mode == "system_default":
        return QoSProfile(
            depth=depth,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.SYSTEM_DEFAULT,
            durability=DurabilityPolicy.SYSTEM_DEFAULT,
        )
    raise ValueError(f"input_qos must be one of {', '.join(INPUT_QOS_MODES)}, got '{mode}'")


def output_qos(depth: int) -> QoSProfile:
    """Reliable keep-last: reliable and best-effort readers both match it."""
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def describe(qos: QoSProfile) -> str:
    """'reliable/volatile' style summary for logs and diagnostics."""
    return f"{qos.reliability.name.lower()}/{qos.durability.name.lower()}"


def fastdds_profile_path() -> Path:
    """The shipped Fast DDS profile: from the installed share/ directory, else the source tree."""
    try:
        installed = Path(get_package_share_directory("edgestereo_ros")) / "config" / PROFILE_FILE
        if installed.is_file():
            return installed
    except (PackageNotFoundError, OSError):  # not installed, or no ament environment
        pass
    source = Path(__file__).resolve().parents[2] / "config" / PROFILE_FILE
    if not source.is_file():
        raise FileNotFoundError(
            f"Fast DDS profile {PROFILE_FILE} is neither installed in share/edgestereo_ros/config "
            f"nor at {source}"
        )
    return source
