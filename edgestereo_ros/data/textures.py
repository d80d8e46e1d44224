# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Texture sources for synthetic scenes: photographs shipped with scikit-image and
scikit-learn (or a directory of photos, see photo_cache.py), procedural patterns, and tiled
(repetitive) textures. The Middlebury Motorcycle pair is never used: it is the real evaluation
image."""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

__all__ = ["photo_textures", "procedural_texture", "tiled_texture", "PHOTO_NAMES"]

PHOTO_NAMES = (
    "astronaut",
    "brick",
    "camera",
    "cat",
    "chelsea",
    "clock",
    "coffee",
    "coins",
    "colorwheel",
    "grass",
    "gravel",
    "hubble_deep_field",
    "immunohistochemistry",
    "moon",
    "page",
    "retina",
    "rocket",
    "text",
)


@functools.lru_cache(maxsize=2)
def photo_textures(photo_dir: str | None = None) -> tuple[np.ndarray, ...]:
    """All bundled photographs as H x W x 3 uint8 RGB (grey ones replicated), loaded once,
    followed by those of ``photo_dir`` where one is given."""
    if photo_dir is not None:
        from .photo_cache import load_photo_dir

        return photo_textures() + load_photo_dir(Path(photo_dir))
    import skimage.data
    from sklearn.datasets import load_sample_images

    photos = [getattr(skimage.data, name)() for name in PHOTO_NAMES]
    photos += list(load_sample_images().images)
    out = []
    for photo in photos:
        photo = np.asarray(photo)
        if photo.ndim == 2:
            photo = np.repeat(photo[..., None], 3, axis=2)
        out.append(np.ascontiguousarray(photo[..., :3].astype(np.uint8)))
    return tuple(out)


def _fractal_noise(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    img = np.zeros((h, w, 3), np.float32)
    amplitude, total = 1.0, 0.0
    for octave in range(2, 8):
        cells = 2**octave
        small = rng.random((cells + 1, int(cells * w / h) + 2, 3), dtype=np.float32)
        img += amplitude * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amplitude
        amplitude *= rng.uniform(0.6, 0.95)
    img /= total
    img = (img - img.min()) / max(float(img.max() - img.min()), 1e-6)
    return img


def procedural_texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Fractal noise, stripes, checkers or a flat (textureless) colour; H x W x 3 uint8."""
    kind = rng.choice(["noise", "noise", "noise", "stripes", "checkers", "flat"])
    c0 = rng.random(3)
    c1 = np.clip(1.0 - c0 + rng.uniform(-0.2, 0.2, 3), 0, 1)  # contrasting colours
    if kind == "noise":
        img = _fractal_noise(rng, h, w)
        img = c0 * (1 - img) + c1 * img
    elif kind in ("stripes", "checkers"):
        period = rng.uniform(4, 40)
        angle = rng.uniform(0, np.pi)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        u = xx * np.cos(angle) + yy * np.sin(angle)
        pattern = (np.floor(u / period) % 2).astype(np.float32)
        if kind == "checkers":
            v = -xx * np.sin(angle) + yy * np.cos(angle)
            pattern = np.abs(pattern - (np.floor(v / period) % 2))
        img = c0 * (1 - pattern[..., None]) + c1 * pattern[..., None]
        img = img + 0.08 * _fractal_noise(rng, h, w) * rng.random()
    else:
        img = np.broadcast_to(c0, (h, w, 3)) + 0.02 * rng.standard_normal((h, w, 3))
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def tiled_texture(rng: np.random.Generator, h: int, w: int, source: np.ndarray) -> np.ndarray:
    """A tile of ``source`` (8-64 px a side, optionally mirrored) repeated over H x W and
    slightly rotated: bricks, tiles, fences and shelves, where matching meets many equally
    good candidates."""
    th, tw = (int(v) for v in rng.integers(8, 65, 2))
    sh, sw = source.shape[:2]
    y, x = int(rng.integers(0, max(sh - th, 0) + 1)), int(rng.integers(0, max(sw - tw, 0) + 1))
    tile = source[y : y + th, x : x + tw]
    if rng.random() < 0.5:
        tile = np.concatenate([tile, tile[:, ::-1]], axis=1)
    canvas = np.tile(tile, (h // tile.shape[0] + 1, w // tile.shape[1] + 1, 1))
    matrix = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(-10, 10), 1.0)
    # whole tiles wrap seamlessly, so the rotated corners stay tiled
    return cv2.warpAffine(
        canvas, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP
    )
