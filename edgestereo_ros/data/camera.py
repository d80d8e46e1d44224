# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Camera realism for synthetic pairs: what a real rig adds on top of a clean rendering.

Zoom and stretch (the pair and its labels resampled, disparity scaled with x), a vertical
misalignment of the right view (imperfect rectification), vignetting that differs between the
views, an occluder eraser in the right view, grey input (mono8 cameras) and JPEG artefacts
(compressed bags). The disparity label stays that of the left view throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["CameraEffects", "apply_camera_effects"]


@dataclass(frozen=True)
class CameraEffects:
    """Probabilities and ranges of each effect; the defaults switch every effect off."""

    zoom: tuple[float, float] = (1.0, 1.0)  # scale drawn from this range (>= 1: zoom in, crop)
    stretch: float = 0.0  # x and y scales differ by up to this fraction
    misalignment: float = 0.0  # probability of a vertical shift of the right view
    misalignment_px: float = 1.0  # that shift's largest |dy| (px)
    vignetting: float = 0.0  # probability of a per-view radial falloff
    eraser: float = 0.0  # probability of 1-2 erased patches in the right view
    grey: float = 0.0  # probability of grey views (replicated to 3 channels)
    jpeg: float = 0.0  # probability of JPEG compression of each view

    @property
    def active(self) -> bool:
        return (
            self.zoom != (1.0, 1.0)
            or self.stretch > 0
            or max(self.misalignment, self.vignetting, self.eraser, self.grey, self.jpeg) > 0
        )


def _zoom(rng: np.random.Generator, scene: dict, effects: CameraEffects) -> dict:
    """Resample the pair by (sx, sy) >= 1 and crop back to its size; disparity scales by sx."""
    h, w = scene["disparity"].shape
    scale = rng.uniform(*effects.zoom)
    stretch = rng.uniform(-effects.stretch, effects.stretch)
    sx, sy = max(scale * (1 + stretch), 1.0), max(scale * (1 - stretch), 1.0)
    if sx == 1.0 and sy == 1.0:
        return scene
    size = (int(np.ceil(w * sx)), int(np.ceil(h * sy)))
    x0 = int(rng.integers(0, size[0] - w + 1))
    y0 = int(rng.integers(0, size[1] - h + 1))

    def resample(image: np.ndarray, interpolation: int) -> np.ndarray:
        out = cv2.resize(image, size, interpolation=interpolation)
        return np.ascontiguousarray(out[y0 : y0 + h, x0 : x0 + w])

    out = dict(scene)
    out["left"] = resample(scene["left"], cv2.INTER_LINEAR)
    out["right"] = resample(scene["right"], cv2.INTER_LINEAR)
    out["disparity"] = resample(scene["disparity"], cv2.INTER_NEAREST) * np.float32(sx)
    for key in ("edge", "occlusion"):
        out[key] = resample(scene[key], cv2.INTER_NEAREST)
    return out


def _misalign(rng: np.random.Generator, image: np.ndarray, limit: float) -> np.ndarray:
    """Shift ``image`` vertically by a sub-pixel amount in [-limit, limit]."""
    dy = rng.uniform(-limit, limit)
    matrix = np.float32([[1, 0, 0], [0, 1, dy]])
    h, w = image.shape[:2]
    return cv2.warpAffine(
        image, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )


def _vignette(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """A radial falloff cos^4-like, its strength and centre drawn per view."""
    h, w = image.shape[:2]
    cx, cy = w * rng.uniform(0.4, 0.6), h * rng.uniform(0.4, 0.6)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xs - cx) ** 2 + (ys - cy) ** 2) / (0.25 * (w * w + h * h))
    gain = 1.0 - rng.uniform(0.1, 0.5) * np.clip(r2, 0, 1.5)
    return np.clip(image.astype(np.float32) * gain[..., None], 0, 255).astype(np.uint8)


def _erase(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Paint 1-2 rectangles (10-25 % of each side) with the image's mean colour, as an
    occluder seen by one camera only."""
    out = image.copy()
    h, w = image.shape[:2]
    mean = image.reshape(-1, 3).mean(axis=0).astype(np.uint8)
    for _ in range(int(rng.integers(1, 3))):
        eh, ew = int(h * rng.uniform(0.1, 0.25)), int(w * rng.uniform(0.1, 0.25))
        y, x = int(rng.integers(0, h - eh + 1)), int(rng.integers(0, w - ew + 1))
        out[y : y + eh, x : x + ew] = mean
    return out


def _grey(image: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return np.repeat(grey[..., None], 3, axis=2)


def _jpeg(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    quality = int(rng.integers(30, 96))
    bgr = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB) if ok else image


def apply_camera_effects(rng: np.random.Generator, scene: dict, effects: CameraEffects) -> dict:
    """``scene`` (render_scene's dict) with the effects applied, in the order a camera adds
    them: geometry (zoom, misalignment), optics (vignetting), occluders, sensor (grey),
    encoding (JPEG)."""
    out = _zoom(rng, scene, effects) if effects.zoom != (1.0, 1.0) or effects.stretch else scene
    left, right = out["left"], out["right"]
    if rng.random() < effects.misalignment:
        right = _misalign(rng, right, effects.misalignment_px)
    if rng.random() < effects.vignetting:
        left, right = _vignette(rng, left), _vignette(rng, right)
    if rng.random() < effects.eraser:
        right = _erase(rng, right)
    if rng.random() < effects.grey:
        left, right = _grey(left), _grey(right)
    if rng.random() < effects.jpeg:
        left, right = _jpeg(rng, left), _jpeg(rng, right)
    return {**out, "left": np.ascontiguousarray(left), "right": np.ascontiguousarray(right)}
