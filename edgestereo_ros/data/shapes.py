# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Foreground silhouettes for synthetic scenes: solid shapes, and the thin structures that the
measured failures show (tapered curved strips, branches, cables, spokes, rails).

Every function returns a uint8 0/1 mask on an h x w canvas and draws from ``rng`` only.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["solid_mask", "thin_mask", "THIN_KINDS"]

THIN_KINDS = ("strip", "branches", "cable", "spokes", "rails")


def solid_mask(
    rng: np.random.Generator,
    h: int,
    w: int,
    x_lo: int,
    size_range: tuple[float, float] = (0.08, 0.5),
) -> np.ndarray:
    """A random foreground silhouette (polygon, ellipse, bar or pole, some with a hole) centred
    right of ``x_lo``; its size is a fraction ``size_range`` of the canvas."""
    mask = np.zeros((h, w), np.uint8)
    cx, cy = rng.uniform(x_lo, w), rng.uniform(0, h)
    size = rng.uniform(*size_range) * min(h, w - x_lo)
    kind = rng.choice(
        ["polygon", "polygon", "polygon", "ellipse", "ellipse", "bar", "pole"],
        p=[0.3, 0.15, 0.1, 0.15, 0.1, 0.1, 0.1],
    )
    if kind == "polygon":
        n = rng.integers(3, 9)
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = size * rng.uniform(0.4, 1.0, n)
        pts = np.stack([cx + radii * np.cos(angles), cy + radii * np.sin(angles)], 1)
        cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 1)
    elif kind == "ellipse":
        axes = (int(size * rng.uniform(0.3, 1)), int(size * rng.uniform(0.3, 1)))
        cv2.ellipse(mask, (int(cx), int(cy)), axes, rng.uniform(0, 180), 0, 360, 1, -1)
    else:
        thickness = int(rng.integers(2, 7)) if kind == "pole" else int(rng.integers(6, 20))
        length = rng.uniform(0.3, 1.2) * max(h, w)
        angle = rng.uniform(-0.4, 0.4) + (np.pi / 2 if kind == "pole" else rng.uniform(0, np.pi))
        dx, dy = 0.5 * length * np.cos(angle), 0.5 * length * np.sin(angle)
        cv2.line(mask, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), 1, thickness)
    if kind in ("polygon", "ellipse") and rng.random() < 0.25:
        hole = max(2, int(size * rng.uniform(0.1, 0.35)))
        cv2.circle(
            mask,
            (int(cx + rng.uniform(-0.2, 0.2) * size), int(cy + rng.uniform(-0.2, 0.2) * size)),
            hole,
            0,
            -1,
        )
    return mask


def _bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, n: int) -> np.ndarray:
    """n points [n, 2] along the quadratic Bezier curve p0 -> p2 pulled towards p1."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2


def _draw_tapered(mask: np.ndarray, path: np.ndarray, width_start: float, width_end: float):
    """Fill the strip around ``path`` whose width falls linearly from start to end (>= 1 px)."""
    tangent = np.gradient(path, axis=0)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], 1)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-6)
    half = 0.5 * np.linspace(width_start, width_end, len(path))[:, None]
    outline = np.concatenate([path + half * normal, (path - half * normal)[::-1]])
    cv2.fillPoly(mask, [np.round(outline * 16).astype(np.int32)], 1, shift=4)
    if min(width_start, width_end) < 1.5:  # keep the thinnest end connected
        cv2.polylines(mask, [np.round(path).astype(np.int32)], False, 1, 1)


def _random_strip(rng, start: np.ndarray, length: float, angle: float) -> np.ndarray:
    """A curved path of ``length`` px from ``start`` heading at ``angle``, as [64, 2] points."""
    end = start + length * np.array([np.cos(angle), np.sin(angle)])
    bend = rng.uniform(-0.4, 0.4) * length * np.array([-np.sin(angle), np.cos(angle)])
    return _bezier(start, 0.5 * (start + end) + bend, end, 64)


def _strip(rng, mask: np.ndarray) -> None:
    h, w = mask.shape
    start = rng.uniform((0, 0), (w, h))
    path = _random_strip(rng, start, rng.uniform(0.3, 1.0) * max(h, w), rng.uniform(0, 6.3))
    _draw_tapered(mask, path, rng.uniform(3, 16), rng.uniform(1, 3))


def _branches(rng, mask: np.ndarray, depth: int = 2) -> None:
    """A tapered trunk with tapered side branches, recursively (a bare tree or a bush)."""
    h, w = mask.shape
    stack = [(rng.uniform((0, 0.3 * h), (w, h)), rng.uniform(-2.6, -0.5), 0.7 * h, 12.0, 0)]
    while stack:
        start, angle, length, width, level = stack.pop()
        width = max(width * rng.uniform(0.6, 1.0), 1.0)
        path = _random_strip(rng, start, length, angle)
        _draw_tapered(mask, path, width, max(1.0, 0.4 * width))
        if level == depth:
            continue
        for _ in range(int(rng.integers(2, 5))):
            i = int(rng.integers(10, 60))
            stack.append(
                (path[i], angle + rng.uniform(-1.2, 1.2), 0.5 * length, 0.6 * width, level + 1)
            )


def _cable(rng, mask: np.ndarray) -> None:
    """A sagging cable (1-3 px) spanning the canvas, or a bundle of them."""
    h, w = mask.shape
    for _ in range(int(rng.integers(1, 4))):
        y0, y1 = rng.uniform(0, h, 2)
        sag = rng.uniform(0, 0.3) * h
        x = np.linspace(-0.1 * w, 1.1 * w, 96)
        u = (x - x[0]) / (x[-1] - x[0])
        y = y0 + (y1 - y0) * u + 4 * sag * u * (1 - u)
        pts = np.round(np.stack([x, y], 1) * 16).astype(np.int32)
        cv2.polylines(mask, [pts], False, 1, int(rng.integers(1, 4)), shift=4)


def _spokes(rng, mask: np.ndarray) -> None:
    """A wheel: a rim, a hub and 6-36 radial spokes of 1-2 px."""
    h, w = mask.shape
    centre = rng.uniform((0, 0), (w, h))
    radius = rng.uniform(0.15, 0.5) * min(h, w)
    c = tuple(int(v) for v in centre)
    cv2.circle(mask, c, int(radius), 1, int(rng.integers(2, 8)))
    cv2.circle(mask, c, max(2, int(radius * rng.uniform(0.05, 0.2))), 1, -1)
    count = int(rng.integers(6, 37))
    for angle in rng.uniform(0, 2 * np.pi) + np.arange(count) * 2 * np.pi / count:
        tip = centre + radius * np.array([np.cos(angle), np.sin(angle)])
        cv2.line(mask, c, tuple(int(v) for v in tip), 1, int(rng.integers(1, 3)))


def _rails(rng, mask: np.ndarray) -> None:
    """A railing: 1-3 long rails and evenly spaced thin posts (a repetitive thin structure)."""
    h, w = mask.shape
    tilt = rng.uniform(-0.3, 0.3)
    top = rng.uniform(0.1, 0.6) * h
    height = rng.uniform(0.2, 0.5) * h
    for k in range(int(rng.integers(1, 4))):
        y = top + k * height / 2
        cv2.line(mask, (0, int(y)), (w, int(y + tilt * w)), 1, int(rng.integers(2, 6)))
    spacing = rng.uniform(8, 40)
    post = int(rng.integers(1, 4))
    for x in np.arange(rng.uniform(0, spacing), w, spacing):
        y = top + tilt * x
        cv2.line(mask, (int(x), int(y)), (int(x), int(y + height)), 1, post)


_THIN = {
    "strip": _strip,
    "branches": _branches,
    "cable": _cable,
    "spokes": _spokes,
    "rails": _rails,
}


def thin_mask(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """One thin structure, of a kind drawn from ``THIN_KINDS``."""
    mask = np.zeros((h, w), np.uint8)
    _THIN[THIN_KINDS[int(rng.integers(len(THIN_KINDS)))]](rng, mask)
    return mask
