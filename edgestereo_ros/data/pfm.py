# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""PFM (Portable Float Map) files, as Scene Flow and Middlebury store disparity.

Format (http://www.pauldebevec.com/Research/HDR/PFM/): a text header ``PF`` (3 channels) or
``Pf`` (1 channel), ``width height``, then a scale whose sign gives the byte order (negative:
little endian), one whitespace byte, then float32 rows stored bottom to top.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_pfm", "write_pfm"]


def _header_tokens(data: bytes, path: Path) -> tuple[list[bytes], int]:
    """The four header tokens and the offset of the first data byte."""
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise ValueError(
                f"PFM file {path}: header ended early; expected 'PF|Pf', 'width height' and 'scale'"
            )
        tokens.append(data[start:pos])
    return tokens, pos + 1  # exactly one whitespace byte ends the scale


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file: float32 H x W (``Pf``) or H x W x 3 (``PF``), first row at the top."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PFM file {path} does not exist")
    data = path.read_bytes()
    tokens, offset = _header_tokens(data, path)
    kind = tokens[0]
    if kind not in (b"PF", b"Pf"):
        raise ValueError(
            f"PFM file {path}: expected 'PF' or 'Pf' as the first header token, got {kind[:16]!r}"
        )
    try:
        width, height, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
    except ValueError as exc:
        raise ValueError(
            f"PFM file {path}: expected integer width and height and a float scale in the header, "
            f"got {tokens[1:]}"
        ) from exc
    if width <= 0 or height <= 0 or scale == 0.0:
        raise ValueError(
            f"PFM file {path}: expected positive width and height and a non-zero scale, got "
            f"{width} x {height}, scale {scale}"
        )
    channels = 3 if kind == b"PF" else 1
    count = width * height * channels
    if len(data) - offset < 4 * count:
        raise ValueError(
            f"PFM file {path}: expected {4 * count} data bytes for {width} x {height} x "
            f"{channels}, found {len(data) - offset}"
        )
    dtype = np.dtype("<f4" if scale < 0 else ">f4")
    array = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.flipud(array.reshape(shape)).astype(np.float32)


def write_pfm(path: str | Path, array: np.ndarray, little_endian: bool = True) -> Path:
    """Write an H x W or H x W x 3 float array as PFM (scale -1 little endian, +1 big endian)."""
    path = Path(path)
    array = np.asarray(array)
    if not (array.ndim == 2 or (array.ndim == 3 and array.shape[2] in (1, 3))) or not np.issubdtype(
        array.dtype, np.number
    ):
        raise ValueError(
            f"write_pfm({path}): expected a numeric H x W or H x W x 3 array, got {array.dtype} "
            f"{array.shape}"
        )
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    kind = "PF" if array.ndim == 3 else "Pf"
    height, width = array.shape[:2]
    dtype = np.dtype("<f4" if little_endian else ">f4")
    header = f"{kind}\n{width} {height}\n{-1.0 if little_endian else 1.0}\n".encode("ascii")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(header + np.ascontiguousarray(np.flipud(array), dtype=dtype).tobytes())
    return path
