# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Layered synthetic stereo scenes (FlyingThings-like, 2.5-D) generated on the fly.

A slanted background plane, often a ground plane below a horizon (disparity rising towards the
bottom of the image, as in indoor and driving scenes), and several foreground layers (polygons,
ellipses, thin bars and poles, shapes with holes), each with its own planar disparity
d = a + b*x + c*y, some strongly slanted. Layers are composited per pixel by disparity (the
nearer surface wins) in both views, so occlusions in the right view are correct even where
planes intersect. Every layer is textured, with its own shading ramp, in left-view
coordinates; the right view samples it at x_l = (x_r + a + c*y) / (1 - b), the exact inverse
of x_r = x_l - d(x_l, y). Each sample gives left, right, dense disparity and an edge label on
object and depth boundaries. Deterministic by (seed, index).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .camera import CameraEffects, apply_camera_effects
from .shapes import solid_mask, thin_mask
from .surfaces import Surface, curved_surface
from .textures import photo_textures, procedural_texture, tiled_texture

__all__ = ["SyntheticStereo", "SceneSettings", "render_scene", "write_dataset", "HELD_OUT_SEED"]

RANGE_PRIORS = ("uniform", "log-uniform")

# scenes for evaluation during and after training; training seeds stay far below
HELD_OUT_SEED = 7_000_000


@dataclass(frozen=True)
class SceneSettings:
    height: int = 256
    width: int = 384
    # the scene's largest disparity is drawn from this range, uniformly or log-uniformly (as
    # many scenes per octave, so a wide range keeps the small disparities of ordinary scenes)
    max_disparity: tuple[float, float] = (10.0, 80.0)
    range_prior: str = "uniform"
    layers: tuple[int, int] = (4, 12)
    # a ground plane below a horizon, rising to near d_max at the bottom
    ground_probability: float = 0.5
    # foreground planes whose disparity changes by up to d across the image
    strong_slant_probability: float = 0.3
    photo_probability: float = 0.7
    textureless_probability: float = 0.05
    photometric: bool = True  # per-view gain, gamma, blur and noise
    # Data v2 (splits.py); the defaults below render the original scenes unchanged.
    photo_dir: str | None = None  # more photographs beside the bundled ones (photo_cache.py)
    repetitive_probability: float = 0.0  # a layer's texture is a tiled patch
    thin_probability: float = 0.0  # a foreground layer is a thin structure (shapes.py)
    curved_probability: float = 0.0  # a layer's surface is bent (surfaces.py)
    clutter: tuple[int, int] = (0, 0)  # extra small objects at random depths
    camera: CameraEffects = CameraEffects()


def _texture(rng: np.random.Generator, h: int, w: int, settings: SceneSettings) -> np.ndarray:
    """A textured H x W x 3 uint8 canvas: a randomly scaled, rotated crop of
    a photo, a pattern, or a tile of either repeated."""
    if settings.repetitive_probability and rng.random() < settings.repetitive_probability:
        source = _texture(rng, 128, 128, dataclasses.replace(settings, repetitive_probability=0))
        return tiled_texture(rng, h, w, source)
    if rng.random() < settings.textureless_probability:
        colour = rng.integers(0, 256, 3)
        return np.broadcast_to(colour.astype(np.uint8), (h, w, 3)).copy()
    if rng.random() >= settings.photo_probability:
        return procedural_texture(rng, h, w)
    photos = photo_textures(settings.photo_dir)
    photo = photos[rng.integers(len(photos))]
    scale = rng.uniform(0.2, 1.0)  # shrink photos: natural scenes show fine detail at these sizes
    angle = rng.uniform(-30, 30)
    ph, pw = photo.shape[:2]
    matrix = cv2.getRotationMatrix2D((pw / 2, ph / 2), angle, scale)
    matrix[:, 2] += (w / 2 - pw / 2, h / 2 - ph / 2) + rng.uniform(-0.3, 0.3, 2) * (
        pw * scale,
        ph * scale,
    )
    out = cv2.warpAffine(
        photo, matrix, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101
    )
    if rng.random() < 0.5:
        out = cv2.cvtColor(
            cv2.cvtColor(out, cv2.COLOR_RGB2HSV) + np.array([rng.integers(0, 180), 0, 0], np.uint8),
            cv2.COLOR_HSV2RGB,
        )
    return out


def _surface(
    rng: np.random.Generator,
    plane: tuple[float, float, float],
    h: int,
    w: int,
    settings: SceneSettings,
) -> Surface:
    """The layer's plane, bent with ``curved_probability`` (the draw happens only when on)."""
    if settings.curved_probability and rng.random() < settings.curved_probability:
        return curved_surface(rng, plane, h, w)
    return Surface(*plane)


def _foreground_mask(
    rng: np.random.Generator, h: int, w: int, settings: SceneSettings
) -> np.ndarray:
    """A foreground layer's silhouette: a thin structure with ``thin_probability``, else solid."""
    if settings.thin_probability and rng.random() < settings.thin_probability:
        return thin_mask(rng, h, w)
    return solid_mask(rng, h, w, x_lo=0)


def _plane(
    rng: np.random.Generator, d_center: float, h: int, w: int, slope: float
) -> tuple[float, float, float]:
    """(a, b, c) of d = a + b*x + c*y with d = d_center at the image centre."""
    b = rng.uniform(-slope, slope) * d_center / w
    c = rng.uniform(-slope, slope) * d_center / h
    a = d_center - b * w / 2 - c * h / 2
    return a, b, c


def _ramp(rng: np.random.Generator, h: int, w: int, strength: float) -> np.ndarray:
    """A smooth H x W gain field 1 + gx*x + gy*y with |gx|, |gy| <= ``strength`` over the image."""
    gx, gy = rng.uniform(-strength, strength, 2)
    return (
        1.0
        + gx * (np.arange(w, dtype=np.float32)[None] / w - 0.5)
        + gy * (np.arange(h, dtype=np.float32)[:, None] / h - 0.5)
    ).astype(np.float32)


def _shade(rng: np.random.Generator, tex: np.ndarray) -> np.ndarray:
    """A surface's own lighting: a gain ramp over its texture, the same in both views."""
    if rng.random() < 0.5:
        return tex
    gain = _ramp(rng, *tex.shape[:2], 0.6)[..., None]
    return np.clip(tex.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def _ground_plane(
    rng: np.random.Generator, wall: Surface, d_max: float, h: int, w: int
) -> tuple[float, float, float]:
    """A ground plane meeting the background at a horizon row and nearest at the bottom edge."""
    a0, b0, c0 = wall.a, wall.b, wall.c
    y_horizon = rng.uniform(0.2, 0.7) * h
    x_mid = w / 2
    d_horizon = a0 + b0 * x_mid + c0 * y_horizon
    d_bottom = max(d_horizon + 1.0, rng.uniform(0.6, 1.0) * d_max)
    c = (d_bottom - d_horizon) / (h - y_horizon)
    b = b0 + rng.uniform(-0.15, 0.15) * d_bottom / w  # a slightly turned horizon
    a = d_horizon - b * x_mid - c * y_horizon
    return a, b, c


def _photometric(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """Per-view gain, gamma, colour shift, blur and noise (the views differ)."""
    img = image.astype(np.float32) / 255.0
    img = img ** rng.uniform(0.8, 1.25)
    img = img * rng.uniform(0.8, 1.2) * rng.uniform(0.95, 1.05, 3) + rng.uniform(-0.05, 0.05)
    img = img * _ramp(rng, *img.shape[:2], 0.1)[..., None]  # uneven exposure across the view
    if rng.random() < 0.3:
        img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.2))
    img = img + rng.normal(0, rng.uniform(0, 0.02), img.shape).astype(np.float32)
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def _largest_disparity(rng: np.random.Generator, settings: SceneSettings) -> float:
    low, high = settings.max_disparity
    if settings.range_prior == "log-uniform":
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))
    if settings.range_prior != "uniform":
        raise ValueError(
            f"SceneSettings.range_prior {settings.range_prior!r}: expected one of {RANGE_PRIORS}"
        )
    return rng.uniform(low, high)


def render_scene(seed: int, index: int, settings: SceneSettings = SceneSettings()) -> dict:
    """One scene: 'left', 'right' (H x W x 3 uint8 RGB), 'disparity' (float32, left view),
    'edge' (float32 0/1 on layer boundaries) and 'occlusion' (float32 1 where the right view
    does not see the left pixel)."""
    rng = np.random.default_rng([seed, index])
    h, w = settings.height, settings.width
    d_max = _largest_disparity(rng, settings)
    margin = int(np.ceil(d_max * 1.3)) + 2
    cw = w + margin  # left-view canvas wide enough for every right-view pixel: x_l = x_r + d
    ys, xs = np.mgrid[0:h, 0:cw].astype(np.float32)
    xr = xs[:, :w]

    n_layers = int(rng.integers(settings.layers[0], settings.layers[1] + 1))
    background = rng.uniform(0.05, 0.6) * d_max
    depths = np.sort(rng.uniform(background, d_max, n_layers))
    surfaces = [_surface(rng, _plane(rng, max(background, 0.5), h, cw, slope=0.6), h, cw, settings)]
    masks = [np.ones((h, cw), np.uint8)]
    if rng.random() < settings.ground_probability:
        surfaces.append(Surface(*_ground_plane(rng, surfaces[0], d_max, h, cw)))
        masks.append(None)  # everywhere: the disparity test keeps it below its horizon
    for d_center in depths:
        slope = 1.0 if rng.random() < settings.strong_slant_probability else 0.3
        plane = _plane(rng, max(d_center, 0.5), h, cw, slope=slope)
        surfaces.append(_surface(rng, plane, h, cw, settings))
        masks.append(_foreground_mask(rng, h, cw, settings))
    if settings.clutter[1] > 0:
        for d_center in rng.uniform(background, d_max, rng.integers(*settings.clutter) + 1):
            surfaces.append(Surface(*_plane(rng, max(d_center, 0.5), h, cw, slope=0.3)))
            masks.append(solid_mask(rng, h, cw, x_lo=0, size_range=(0.02, 0.1)))

    left = np.zeros((h, cw, 3), np.uint8)
    right = np.zeros((h, w, 3), np.uint8)
    label_right = np.zeros((h, w), np.int16)
    disp_right = np.full((h, w), -1.0, np.float32)  # z-buffers: the larger disparity is nearer
    disp_left = np.full((h, cw), -1.0, np.float32)
    label = np.zeros((h, cw), np.int16)
    for layer, (surface, mask) in enumerate(zip(surfaces, masks)):
        tex = _shade(rng, _texture(rng, h, cw, settings))
        mask = np.ones((h, cw), np.uint8) if mask is None else mask
        d_plane = surface.disparity(xs, ys)
        on = mask.astype(bool) & (d_plane > 0) & (d_plane > disp_left)
        left[on] = tex[on]
        disp_left[on] = d_plane[on]
        label[on] = layer
        map_x = surface.source_x(xr, ys[:, :w])
        map_y = ys[:, :w]
        tex_r = cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        mask_r = cv2.remap(
            mask, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        ).astype(bool)
        d_seen = map_x - xr  # the plane's disparity at the left pixel this right pixel sees
        mask_r &= (d_seen > 0) & (d_seen > disp_right)
        right[mask_r] = tex_r[mask_r]
        disp_right[mask_r] = d_seen[mask_r]
        label_right[mask_r] = layer

    left, disp_left, label = left[:, :w], disp_left[:, :w], label[:, :w]
    edge = np.zeros((h, w), np.float32)
    boundary_x = label[:, 1:] != label[:, :-1]
    boundary_y = label[1:, :] != label[:-1, :]
    edge[:, 1:][boundary_x] = 1.0
    edge[:, :-1][boundary_x] = 1.0
    edge[1:, :][boundary_y] = 1.0
    edge[:-1, :][boundary_y] = 1.0
    # A left pixel is occluded when the right view shows another layer at x - d (or none).
    x_match = np.round(xs[:, :w] - disp_left).astype(np.int64)
    inside = (x_match >= 0) & (x_match < w)
    seen = np.take_along_axis(label_right, np.clip(x_match, 0, w - 1), axis=1)
    occluded = ~inside | (seen != label)
    if settings.photometric:
        left, right = _photometric(rng, left), _photometric(rng, right)
    scene = {
        "left": np.ascontiguousarray(left),
        "right": right,
        "disparity": np.ascontiguousarray(disp_left),
        "edge": edge,
        "occlusion": occluded.astype(np.float32),
    }
    return apply_camera_effects(rng, scene, settings.camera) if settings.camera.active else scene


class SyntheticStereo:
    """Indexable, endless synthetic stereo set; usable as a torch Dataset (returns numpy dicts)."""

    def __init__(
        self,
        seed: int = 0,
        length: int = 1_000_000,
        settings: SceneSettings | None = None,
        **overrides,
    ) -> None:
        self.seed = seed
        self.length = length
        self.settings = settings or SceneSettings(**overrides)

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < self.length:
            raise IndexError(index)
        return render_scene(self.seed, index, self.settings)


def write_dataset(
    out_dir: str | Path, count: int, seed: int = 0, settings: SceneSettings = SceneSettings()
) -> Path:
    """Write ``count`` scenes as left/right PNGs, disparity PFM-compatible .npy and edge PNGs."""
    out = Path(out_dir)
    for sub in ("left", "right", "disparity", "edge"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    for i in range(count):
        scene = render_scene(seed, i, settings)
        name = f"{i:06d}"
        cv2.imwrite(
            str(out / "left" / f"{name}.png"), cv2.cvtColor(scene["left"], cv2.COLOR_RGB2BGR)
        )
        cv2.imwrite(
            str(out / "right" / f"{name}.png"), cv2.cvtColor(scene["right"], cv2.COLOR_RGB2BGR)
        )
        np.save(out / "disparity" / f"{name}.npy", scene["disparity"])
        cv2.imwrite(str(out / "edge" / f"{name}.png"), (scene["edge"] * 255).astype(np.uint8))
    return out
