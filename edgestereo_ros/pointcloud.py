"""``points2`` and ``depth``: the disparity reprojected to 3-D, the cloud laid out
as stereo_image_proc's PointCloudNode does, the depth image as REP 118 (32FC1,
metres, NaN where unknown).

Geometry of a rectified pair (image_geometry's StereoCameraModel, OpenCV's Q matrix), with
``d`` the network's disparity in pixels (x_left - x_right) and ``T`` the baseline:

    Z = f_x * T / (d - (c_x^l - c_x^r)),   X = (u - c_x^l) * Z / f_x,   Y = (v - c_y^l) * Z / f_y

in the left camera's optical frame (the left image's ``frame_id``). The cloud is organized
(height x width), invalid points are NaN and ``is_dense`` is false. Fields: x, y, z as FLOAT32
and, with colour, rgb as a FLOAT32 whose bytes are 0x00RRGGBB; each group padded to 16 bytes as
PointCloud2Modifier's "xyz", "rgb" (32 bytes a point), or packed (16) with ``avoid_padding``.
"""

from __future__ import annotations

import array
import sys
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np
from sensor_msgs.msg import CameraInfo, PointCloud2, PointField
from std_msgs.msg import Header

from .conversions import has_projection, projection

__all__ = [
    "StereoCamera",
    "stereo_camera",
    "middlebury_camera",
    "depth",
    "reproject",
    "point_layout",
    "point_cloud_message",
    "cloud_arrays",
    "write_ply",
]


class StereoCamera(NamedTuple):
    """The rectified left camera's intrinsics, the baseline (m) and c_x^l - c_x^r (px)."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    cx_offset: float


def stereo_camera(
    left_info: Optional[CameraInfo], right_info: Optional[CameraInfo]
) -> Optional[StereoCamera]:
    """From both projection matrices P (ROI and binning applied); None until both have arrived
    with a usable P (``has_projection``) and a baseline."""
    if not (has_projection(left_info) and has_projection(right_info)) or right_info.p[3] == 0.0:
        return None
    left, right = projection(left_info), projection(right_info)
    return StereoCamera(
        left.fx, left.fy, left.cx, left.cy, -right.tx / right.fx, left.cx - right.cx
    )


def middlebury_camera(calib) -> StereoCamera:
    """The StereoCamera of a Middlebury 2014 ``calib.txt``
    (``data.loaders.MiddleburyCalib``; baseline in mm)."""
    cam0 = calib.cam0
    return StereoCamera(
        float(cam0[0, 0]),
        float(cam0[1, 1]),
        float(cam0[0, 2]),
        float(cam0[1, 2]),
        calib.baseline / 1000.0,
        -float(calib.doffs),
    )


def depth(
    disparity: np.ndarray, camera: StereoCamera, invalid: Optional[np.ndarray] = None
) -> np.ndarray:
    """H x W disparity (px) -> H x W float32 Z (m, REP 118); NaN where ``invalid`` or where the
    corrected disparity is not positive (a point at or behind infinity)."""
    corrected = np.asarray(disparity, dtype=np.float32) - np.float32(camera.cx_offset)
    bad = ~(corrected > 0)
    if invalid is not None:
        bad |= invalid
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.float32(camera.fx * camera.baseline) / corrected
    z[bad] = np.nan
    return z


def reproject(
    disparity: np.ndarray, camera: StereoCamera, invalid: Optional[np.ndarray] = None
) -> np.ndarray:
    """H x W disparity (px) -> H x W x 3 float32 points (m); NaN where ``depth`` is."""
    z = depth(disparity, camera, invalid)
    height, width = z.shape
    points = np.empty((height, width, 3), np.float32)
    points[..., 2] = z
    np.multiply(
        z,
        ((np.arange(width, dtype=np.float32) - np.float32(camera.cx)) / np.float32(camera.fx))[
            None, :
        ],
        out=points[..., 0],
    )
    np.multiply(
        z,
        ((np.arange(height, dtype=np.float32) - np.float32(camera.cy)) / np.float32(camera.fy))[
            :, None
        ],
        out=points[..., 1],
    )
    return points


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
    points: np.ndarray, color: Optional[np.ndarray], header: Header, avoid_padding: bool = False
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


def cloud_arrays(msg) -> tuple[np.ndarray, Optional[np.ndarray]]:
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


def write_ply(path: str | Path, points: np.ndarray, colors: Optional[np.ndarray] = None) -> int:
    """The finite points of H x W x 3 (or N x 3) ``points`` as a binary PLY (with uint8 RGB
    ``colors``); returns how many were written."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    keep = np.isfinite(points).all(axis=1)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.empty(int(keep.sum()), dtype=fields)
    for i, axis in enumerate("xyz"):
        vertices[axis] = points[keep, i]
    if colors is not None:
        rgb = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[keep]
        for i, channel in enumerate(("red", "green", "blue")):
            vertices[channel] = rgb[:, i]
    properties = "".join(
        f"property {'float' if kind == '<f4' else 'uchar'} {name}\n" for name, kind in fields
    )
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex "
        f"{len(vertices)}\n{properties}end_header\n"
    )
    with open(path, "wb") as out:
        out.write(header.encode("ascii"))
        out.write(vertices.tobytes())
    return len(vertices)
