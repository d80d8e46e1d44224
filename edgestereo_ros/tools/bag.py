# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bag``: every stereo pair of a rosbag2 through the network, outputs to a new bag.

Bags are read and written with rosbags (sqlite3 or mcap); messages are (de)serialized by
rclpy and built by the same code as the live node's, so both give the same stamps and maps.
Offline nothing is dropped: each matched pair is processed. Pairs run side by side on
``--workers`` threads, as in the node, and are written in the order they matched.
"""

from __future__ import annotations

import argparse
import posixpath
import sys
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, NamedTuple

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Header
from tqdm import tqdm

from ..model import StereoPredictor, WeightsError
from ..ros.compressed import COMPRESSED_SUFFIX, compressed_to_array
from ..ros.conversions import MAX_IMAGE_PIXELS, image_to_array, validate_pair
from ..ros.outputs import CloudLayout, PairOutputs, pair_outputs
from ..stereo.camera import ImageError
from ..stereo.invalidation import WINDOW
from ..stereo.options import (
    add_fusion_arguments,
    add_predictor_arguments,
    at_least_one,
    predictor_options,
)
from ..stereo.pipeline import OutputSelection
from ..stereo.rectification import StereoRectifier
from ..stereo.sync import LEFT, RIGHT, StereoSynchronizer

__all__ = [
    "add_arguments",
    "run",
    "bag_job",
    "process_bag",
    "BagJob",
    "BagError",
    "BagTopics",
    "BagPair",
    "PairReader",
]

IMAGE_TYPE, COMPRESSED_TYPE, INFO_TYPE = (
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
)
# raw, or image_transport compressed (jpeg, png)
IMAGE_CLASSES = {IMAGE_TYPE: Image, COMPRESSED_TYPE: CompressedImage}
OUTPUT_TYPES = {
    "disparity": "stereo_msgs/msg/DisparityImage",
    "disparity_image": IMAGE_TYPE,
    "edge": IMAGE_TYPE,
    "confidence": IMAGE_TYPE,
    "depth": IMAGE_TYPE,
    "points2": "sensor_msgs/msg/PointCloud2",
}
STORAGES = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}


class BagError(RuntimeError):
    """The input bag lacks a topic, or the output cannot be written."""


def _non_negative(text: str) -> float:
    value = float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"expected a value >= 0, got {text}")
    return value


def _unit_interval(text: str) -> float:
    value = float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a value in [0, 1], got {text}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=Path, help="rosbag2 directory (sqlite3 or mcap), or a .db3 / .mcap file"
    )
    parser.add_argument("output", type=Path, help="rosbag2 directory to create (must not exist)")
    parser.add_argument(
        "--left",
        required=True,
        help="left rectified image topic (raw with --rectify): sensor_msgs/Image, or "
        "CompressedImage (.../compressed)",
    )
    parser.add_argument(
        "--right",
        required=True,
        help="right rectified image topic (raw with --rectify): sensor_msgs/Image, or "
        "CompressedImage",
    )
    parser.add_argument(
        "--rectify",
        action="store_true",
        help="the image topics hold unrectified camera images (image_raw): rectify each with its "
        "camera_info (D, K, R, P) as image_proc does; needs --left-info and --right-info",
    )
    parser.add_argument("--left-info", help="left camera_info topic")
    parser.add_argument(
        "--right-info", help="right camera_info topic (gives DisparityImage f and t)"
    )
    parser.add_argument(
        "--namespace",
        help="namespace of the output topics; default: two levels above --left, less /compressed "
        "(/stereo/left/image_rect -> /stereo)",
    )
    parser.add_argument(
        "--storage", choices=sorted(STORAGES), help="output storage; default: the input's"
    )
    add_predictor_arguments(parser)
    parser.add_argument(
        "--approximate-sync",
        type=_non_negative,
        metavar="SECONDS",
        help="pair by nearest stamp within SECONDS instead of equal stamps",
    )
    parser.add_argument(
        "--queue-size",
        type=at_least_one,
        default=100,
        help="frames per side waiting for a partner (default 100)",
    )
    parser.add_argument(
        "--max-image-pixels",
        type=at_least_one,
        default=MAX_IMAGE_PIXELS,
        help=f"larger images are skipped (default {MAX_IMAGE_PIXELS})",
    )
    parser.add_argument("--no-edge", action="store_true", help="do not write the edge topic")
    parser.add_argument(
        "--confidence",
        action="store_true",
        help="also write confidence (32FC1 in [0, 1]), as the node's publish_confidence",
    )
    parser.add_argument(
        "--depth",
        action="store_true",
        help="also write depth (32FC1 metres, NaN where invalid; needs --left-info and "
        "--right-info)",
    )
    parser.add_argument(
        "--points",
        choices=("padded", "packed"),
        help="also write points2 (needs --left-info and --right-info), 32-byte padded or 16-byte "
        "packed points, as the node's publish_points and avoid_point_cloud_padding",
    )
    parser.add_argument(
        "--no-color",
        action="store_true",
        help="points2 without the rgb field (the node's use_color false)",
    )
    parser.add_argument(
        "--max-disparity-spread",
        type=_non_negative,
        default=0.0,
        metavar="PX",
        help=f"mark pixels whose disparity spans more than PX in their {WINDOW}x{WINDOW} "
        "neighbourhood invalid, as the node's parameter (default 0: every pixel valid)",
    )
    parser.add_argument(
        "--min-confidence",
        type=_unit_interval,
        default=0.0,
        metavar="C",
        help="mark pixels whose confidence is below C (0..1) invalid, as the node's parameter "
        "(default 0: off)",
    )
    add_fusion_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    try:
        if not args.input.exists():
            raise BagError(f"input {args.input} does not exist")
        if args.output.exists():
            raise BagError(f"output {args.output} already exists; choose a new directory")
        for option, wanted, why in (
            ("--depth", args.depth, "depth is reprojected with both projection matrices"),
            ("--points", args.points, "depth is reprojected with both projection matrices"),
            ("--rectify", args.rectify, "each image is rectified with its camera's calibration"),
        ):
            if wanted and not (args.left_info and args.right_info):
                raise BagError(f"{option} needs --left-info and --right-info: {why}")
        options = predictor_options(args)
        summary = process_bag(options.load(), bag_job(args), options.worker_count)
    except (WeightsError, BagError, ReaderError, WriterError) as exc:
        print(f"edgestereo bag: {exc}", file=sys.stderr)
        return 1
    print(summary)
    return 0


def bag_job(args: argparse.Namespace) -> BagJob:
    """The BagJob the command line asks for."""
    return BagJob(
        args.input,
        args.output,
        BagTopics(args.left, args.right, args.left_info, args.right_info),
        rectify=args.rectify,
        namespace=args.namespace,
        storage=args.storage,
        approximate_sync=args.approximate_sync,
        queue_size=args.queue_size,
        max_image_pixels=args.max_image_pixels,
        selection=OutputSelection(
            edge=not args.no_edge,
            depth=args.depth,
            points=args.points is not None,
            max_disparity_spread=args.max_disparity_spread,
            confidence=args.confidence,
            min_confidence=args.min_confidence,
            sgbm_fusion=args.sgbm_fusion,
            sgbm_num_disparities=args.sgbm_num_disparities,
        ),
        layout=CloudLayout(color=not args.no_color, packed=args.points == "packed"),
        progress=not args.quiet,
    )


def _input_storage(path: Path) -> str:
    files = [path] if path.is_file() else list(path.iterdir())
    return "mcap" if any(f.suffix == ".mcap" for f in files) else "sqlite3"


def _connections(reader: Reader, topic: str | None, msgtypes: tuple[str, ...], option: str) -> list:
    if topic is None:
        return []
    found = [c for c in reader.connections if c.topic == topic]
    if not found or any(c.msgtype not in msgtypes for c in found):
        offered = sorted({c.topic for c in reader.connections if c.msgtype in msgtypes})
        raise BagError(
            f"{option} {topic}: no {' or '.join(msgtypes)} topic of that name in the bag; it has "
            f"{', '.join(offered) or 'none'}"
        )
    return found


def _image(msg, max_pixels: int, topic: str):
    """A raw or compressed image message as a numpy array (ImageError if it cannot be read)."""
    if isinstance(msg, CompressedImage):
        return compressed_to_array(msg, max_pixels, topic)
    return image_to_array(msg, max_pixels, topic)


class BagTopics(NamedTuple):
    """The stereo topics of a bag: images (raw or compressed) and, optionally, camera_infos."""

    left: str
    right: str
    left_info: str | None = None
    right_info: str | None = None


class BagPair(NamedTuple):
    """One matched pair, decoded (and rectified where asked); ``stamp_ns`` is the bag time at
    which the pair was complete, ``infos`` the latest camera_infos then."""

    stamp_ns: int
    header: Header
    left: np.ndarray
    right: np.ndarray
    infos: tuple[CameraInfo | None, CameraInfo | None]


class PairReader:
    """The matched stereo pairs of an open bag, in recording order. Pairs that cannot be read
    are skipped, counted in ``rejected`` and reported on stderr with their stamp and reason."""

    def __init__(
        self,
        reader: Reader,
        topics: BagTopics,
        *,
        rectify: bool = False,
        queue_size: int = 100,
        approximate_sync: float | None = None,
        max_image_pixels: int = MAX_IMAGE_PIXELS,
        progress: bool = False,
    ) -> None:
        self.reader, self.topics, self.max_image_pixels, self.progress = (
            reader,
            topics,
            max_image_pixels,
            progress,
        )
        image_connections = [
            (side, c)
            for side, topic, option in (
                (LEFT, topics.left, "--left"),
                (RIGHT, topics.right, "--right"),
            )
            for c in _connections(reader, topic, tuple(IMAGE_CLASSES), option)
        ]
        self.images = {c.id: side for side, c in image_connections}
        self.image_classes = {c.id: IMAGE_CLASSES[c.msgtype] for _, c in image_connections}
        self.cameras = {
            c.id: side
            for side, topic, option in (
                (LEFT, topics.left_info, "--left-info"),
                (RIGHT, topics.right_info, "--right-info"),
            )
            for c in _connections(reader, topic, (INFO_TYPE,), option)
        }
        self.sync = StereoSynchronizer(
            queue_size, approximate_sync is not None, approximate_sync or 0.0
        )
        self.rectifier = StereoRectifier() if rectify else None
        self.rejected = 0

    def __iter__(self) -> Iterator[BagPair]:
        topics = self.topics
        infos: list[CameraInfo | None] = [None, None]
        wanted = [c for c in self.reader.connections if c.id in self.images or c.id in self.cameras]
        messages = tqdm(
            self.reader.messages(connections=wanted),
            total=sum(c.msgcount for c in wanted),
            unit="msg",
            disable=not self.progress,
            file=sys.stderr,
        )
        for connection, log_ns, raw in messages:
            if connection.id in self.cameras:
                infos[self.cameras[connection.id]] = deserialize_message(bytes(raw), CameraInfo)
                continue
            msg = deserialize_message(bytes(raw), self.image_classes[connection.id])
            pair = self.sync.add(
                self.images[connection.id],
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                (log_ns, msg),
            )
            if pair is None:
                continue
            (left_ns, left_msg), (right_ns, right_msg) = pair.left, pair.right
            try:
                left = _image(left_msg, self.max_image_pixels, topics.left)
                right = _image(right_msg, self.max_image_pixels, topics.right)
                validate_pair(left, right, topics.left, topics.right)
                if self.rectifier is not None:
                    left, right = self.rectifier(
                        left,
                        right,
                        infos,
                        (topics.left, topics.right),
                        (topics.left_info, topics.right_info),
                    )
            except ImageError as exc:
                self.rejected += 1
                messages.write(
                    f"skipped the pair stamped {pair.stamp_ns} ns: {exc}", file=sys.stderr
                )
                continue
            yield BagPair(
                max(left_ns, right_ns), left_msg.header, left, right, (infos[LEFT], infos[RIGHT])
            )


@dataclass(frozen=True)
class BagJob:
    """What ``process_bag`` reads, how it pairs and prepares the images, and what it writes."""

    input: Path
    output: Path
    topics: BagTopics
    rectify: bool = False
    namespace: str | None = None  # default: two levels above the left topic
    storage: str | None = None  # default: the input's
    approximate_sync: float | None = None  # seconds; None = equal stamps
    queue_size: int = 100
    max_image_pixels: int = MAX_IMAGE_PIXELS
    selection: OutputSelection = OutputSelection()
    layout: CloudLayout = CloudLayout()
    progress: bool = True

    @property
    def output_namespace(self) -> str:
        base = self.topics.left.rstrip("/").removesuffix(COMPRESSED_SUFFIX)
        return self.namespace or posixpath.dirname(posixpath.dirname(base)) or "/"


def _serialized(outputs: PairOutputs) -> PairOutputs:
    """The messages serialized on the worker that built them."""
    return outputs._replace(
        messages={name: serialize_message(msg) for name, msg in outputs.messages.items()}
    )


def process_bag(predictor: StereoPredictor, job: BagJob, workers: int = 1) -> str:
    """Run every pair of ``job.input`` on ``workers`` threads; returns a one-line summary."""
    namespace = job.output_namespace
    typestore = get_typestore(Stores.ROS2_JAZZY)
    selection = job.selection
    written = without_3d = 0
    start = time.monotonic()
    with (
        Reader(job.input) as reader,
        ThreadPoolExecutor(workers, thread_name_prefix="edgestereo-bag") as pool,
    ):
        pairs = PairReader(
            reader,
            job.topics,
            rectify=job.rectify,
            queue_size=job.queue_size,
            approximate_sync=job.approximate_sync,
            max_image_pixels=job.max_image_pixels,
            progress=job.progress,
        )
        storage = job.storage or _input_storage(job.input)
        with Writer(job.output, version=9, storage_plugin=STORAGES[storage]) as writer:
            skipped = {
                name
                for name, wanted in (
                    ("edge", selection.edge),
                    ("confidence", selection.confidence),
                    ("depth", selection.depth),
                    ("points2", selection.points),
                )
                if not wanted
            }
            outputs = {
                name: writer.add_connection(
                    posixpath.join(namespace, name), msgtype, typestore=typestore
                )
                for name, msgtype in OUTPUT_TYPES.items()
                if name not in skipped
            }
            # (bag time, outputs), in the order the pairs matched
            in_flight: deque[tuple[int, Future]] = deque()

            def write_oldest() -> None:
                nonlocal written, without_3d
                stamp, future = in_flight.popleft()
                result = future.result()
                for name, data in result.messages.items():
                    writer.write(outputs[name], stamp, data)
                without_3d += result.result.missing_camera
                written += 1

            def outputs_of(pair: BagPair) -> PairOutputs:
                return _serialized(
                    pair_outputs(
                        predictor,
                        pair.left,
                        pair.right,
                        pair.header,
                        pair.infos,
                        selection,
                        job.layout,
                    )
                )

            for pair in pairs:
                in_flight.append((pair.stamp_ns, pool.submit(outputs_of, pair)))
                if len(in_flight) > workers:  # one pair waits beside each busy worker
                    write_oldest()
            while in_flight:
                write_oldest()
    rejected, unmatched = pairs.rejected, pairs.sync.unmatched
    if written == 0 and rejected == 0:
        raise BagError(
            f"no stereo pair matched between {job.topics.left} and {job.topics.right} "
            f"({unmatched} unmatched frames); try --approximate-sync"
        )
    topics = ", ".join(posixpath.join(namespace, name) for name in outputs)
    return (
        f"{written} pairs written to {job.output} ({storage}: {topics}) in "
        f"{time.monotonic() - start:.1f} s; {unmatched} unmatched frames, {rejected} rejected "
        "pairs"
        + (
            f"; {without_3d} pairs without depth or points2 (no camera_info with P yet)"
            if selection.needs_camera
            else ""
        )
    )
