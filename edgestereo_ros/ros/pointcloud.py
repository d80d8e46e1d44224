# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``points2``: reprojected points (stereo/reprojection.py) as an organized PointCloud2, laid
out as stereo_image_proc's PointCloudNode does.

The cloud is organized (height x width), invalid points are NaN and ``is_dense`` is false.
Fields: x, y, z as FLOAT32 and, with colour, rgb as a FLOAT32 whose bytes are 0x00RRGGBB; each
group padded to 16 bytes as PointCloud2Modifier's "xyz", "rgb" (32 bytes a point), or packed (16)
with ``avoid_padding``.
"""

from __future__ import annotations

import array
import sys

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

__all__ = [
    "point_layout",
    "point_cloud_message",
    "cloud_arrays",
]


def point_layout(use_color: bool, avoid_padding: bool) -> tuple[list[PointField], int]:
    """The PointCloud2 fields and point_step of stereo_image_proc's cloud for these options."""
    fields = [
        PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, name in enumerate("xyz")
    ]
    if use_color:
        fields.append(
            PointField(
                name="rgb", offset=12 if avoid_padding else 16, datatype=PointField.FLOAT32, count=1
            )
        )
    if avoid_padding:
        return fields, 16 if use_color else 12
    return fields, 32 if use_color else 16


def _rgb_bytes(color: np.ndarray) -> np.ndarray:
    """H x W x 3 RGB or H x W mono (uint8, or uint16 scaled to 8 bits) -> H x W x 3 uint8
    in memory order B, G, R: the low three bytes of a little-endian 0x00RRGGBB (reversed
    on a big-endian host)."""
    color = np.asarray(color)
    if color.dtype == np.uint16:
        color = (color >> 8).astype(np.uint8)
    if color.dtype != np.uint8:
        raise ValueError(f"point colours must be uint8 or uint16, got {color.dtype}")
    bgr = (
        np.broadcast_to(color[..., None], color.shape + (3,))
        if color.ndim == 2
        else color[..., ::-1]
    )
    return bgr if sys.byteorder == "little" else bgr[..., ::-1]


def point_cloud_message(
    points: np.ndarray, color: np.ndarray | None, header: Header, avoid_padding: bool = False
) -> PointCloud2:
    """An organized PointCloud2 of H x W x 3 ``points``, coloured from the left
    image ``color`` (or none)."""
    height, width = points.shape[:2]
    fields, step = point_layout(color is not None, avoid_padding)
    buffer = np.zeros((height, width, step), np.uint8)
    buffer.view(np.float32)[..., :3] = points
    if color is not None:
        if color.shape[:2] != (height, width):
            raise ValueError(
                f"colour image is {color.shape[1]}x{color.shape[0]} but the points are "
                f"{width}x{height}"
            )
        # the bytes of RR, GG and BB in 0x00RRGGBB
        low = fields[3].offset + (0 if sys.byteorder == "little" else 1)
        buffer[..., low : low + 3] = _rgb_bytes(color)
    data = array.array("B")
    data.frombytes(buffer.data.cast("B"))
    msg = PointCloud2(
        header=header,
        height=height,
        width=width,
        fields=fields,
        is_bigendian=sys.byteorder == "big",
        point_step=step,
        row_step=step * width,
        is_dense=False,
    )
    msg.data = data
    return msg


def cloud_arrays(msg) -> tuple[np.ndarray, np.ndarray | None]:
    """An x y z (rgb) FLOAT32 PointCloud2 -> H x W x 3 float32 points and H x W x
    3 uint8 RGB (or None)."""
    offsets = {
        f.name: f.offset for f in msg.fields if f.datatype == PointField.FLOAT32 and f.count == 1
    }
    if not {"x", "y", "z"} <= set(offsets):
        raise ValueError(
            f"expected FLOAT32 fields x, y, z; the cloud has {[f.name for f in msg.fields]}"
        )
    order = ">" if msg.is_bigendian else "<"
    records = np.frombuffer(bytes(msg.data), np.uint8).reshape(
        msg.height, msg.width, msg.point_step
    )
    points = np.stack(
        [
            records[..., offsets[n] : offsets[n] + 4].copy().view(order + "f4")[..., 0]
            for n in "xyz"
        ],
        axis=-1,
    )
    if "rgb" not in offsets:
        return points, None
    packed = records[..., offsets["rgb"] : offsets["rgb"] + 4].copy().view(order + "u4")[..., 0]
    return points, np.stack(
        [(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=-1
    ).astype(np.uint8)
