# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Images for people: colorized disparity with a labelled colour bar, edge maps as PNG, point
clouds seen from aside."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "colorize_disparity",
    "disparity_range",
    "edge_to_png",
    "probability_to_png",
    "render_points",
    "titled",
]

BACKGROUND = (32, 32, 32)  # colour-bar panel, BGR
MIN_BAR_HEIGHT = 32  # rows below which there is no room for a labelled bar
TEXT = (255, 255, 255)


def disparity_range(disp: np.ndarray) -> tuple[float, float]:
    """Robust (vmin, vmax): the 1st and 99th percentiles of valid (finite, > 0) pixels."""
    disp = np.asarray(disp, dtype=np.float32)
    values = disp[np.isfinite(disp) & (disp > 0)]
    if values.size == 0:
        return 0.0, 1.0
    vmin, vmax = (float(v) for v in np.percentile(values, (1.0, 99.0)))
    return vmin, (vmax if vmax > vmin else vmin + 1.0)


def _tick_format(span: float) -> str:
    return "{:.0f}" if span >= 10 else "{:.1f}" if span >= 1 else "{:.2f}"


def _colour_bar(height: int, vmin: float, vmax: float, colormap: int, label: str) -> np.ndarray:
    """An H-tall BGR panel: the colour map from vmax (top) to vmin (bottom) with value labels."""
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, float(np.clip(height / 900.0, 0.3, 1.0))
    thickness = 1 if scale < 0.8 else 2
    text_h = cv2.getTextSize("0", font, scale, thickness)[0][1]
    margin = max(text_h // 2 + 2, height // 20)
    show_label = height >= 120
    top = 2 * text_h + 12 if show_label else margin  # the label sits above the bar's top tick
    bar_w = max(10, height // 25)
    pad = max(6, bar_w // 2)  # horizontal
    bar_h = max(2, height - top - margin)
    ticks = np.linspace(vmax, vmin, 5 if bar_h >= 100 else 3)
    texts = [_tick_format(vmax - vmin).format(v) for v in ticks]
    text_w = max(cv2.getTextSize(t, font, scale, thickness)[0][0] for t in texts)
    label_w = cv2.getTextSize(label, font, scale, thickness)[0][0] if show_label else 0
    width = 2 * pad + max(bar_w + 6 + text_w, label_w)
    panel = np.full((height, width, 3), BACKGROUND, np.uint8)
    # top = vmax
    gradient = np.linspace(255, 0, bar_h).astype(np.uint8)[:, None].repeat(bar_w, axis=1)
    panel[top : top + bar_h, pad : pad + bar_w] = cv2.applyColorMap(gradient, colormap)
    for value, text in zip(ticks, texts):
        y = top + int(round((vmax - value) / (vmax - vmin) * (bar_h - 1)))
        cv2.line(panel, (pad + bar_w, y), (pad + bar_w + 4, y), TEXT, 1)
        cv2.putText(
            panel,
            text,
            (pad + bar_w + 6, y + text_h // 2),
            font,
            scale,
            TEXT,
            thickness,
            cv2.LINE_AA,
        )
    if show_label:
        cv2.putText(panel, label, (pad, text_h + 4), font, scale, TEXT, thickness, cv2.LINE_AA)
    return panel


def colorize_disparity(
    disp: np.ndarray,
    vmin: float | None = None,
    vmax: float | None = None,
    colormap: int = cv2.COLORMAP_TURBO,
    colorbar: bool = True,
    label: str = "disp [px]",
) -> np.ndarray:
    """Float H x W disparity -> H x W' x 3 uint8 **RGB**: colour-mapped, invalid
    (<= 0, non-finite) black.

    Values are clipped to [vmin, vmax] (default ``disparity_range``); ``colorbar`` appends a
    labelled bar on the right, drawn with OpenCV, to maps of at least ``MIN_BAR_HEIGHT`` rows.
    """
    disp = np.asarray(disp, dtype=np.float32)
    if disp.ndim != 2:
        raise ValueError(
            f"colorize_disparity expects an H x W disparity map, got shape {disp.shape}"
        )
    auto_min, auto_max = disparity_range(disp)
    vmin = auto_min if vmin is None else float(vmin)
    vmax = auto_max if vmax is None else float(vmax)
    if not vmax > vmin:
        raise ValueError(f"colorize_disparity: vmax must exceed vmin, got vmin={vmin}, vmax={vmax}")
    valid = np.isfinite(disp) & (disp > 0)
    scaled = np.clip((np.where(valid, disp, vmin) - vmin) / (vmax - vmin), 0.0, 1.0)
    image = cv2.applyColorMap((scaled * 255.0 + 0.5).astype(np.uint8), colormap)
    image[~valid] = 0
    if colorbar and disp.shape[0] >= MIN_BAR_HEIGHT:
        image = np.concatenate(
            [image, _colour_bar(disp.shape[0], vmin, vmax, colormap, label)], axis=1
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def probability_to_png(values: np.ndarray, what: str = "probability") -> np.ndarray:
    """A map H x W in [0, 1] (edge probability, confidence) -> H x W uint8 (0..255); ``what``
    names the map in the error."""
    values = np.asarray(values, dtype=np.float32)
    if values.ndim != 2:
        raise ValueError(f"expected an H x W {what} map, got shape {values.shape}")
    return (np.clip(np.nan_to_num(values), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def edge_to_png(edge: np.ndarray) -> np.ndarray:
    """Edge probability H x W in [0, 1] -> H x W uint8 (0..255)."""
    return probability_to_png(edge, "edge")


def titled(image: np.ndarray, title: str) -> np.ndarray:
    """A copy of an RGB panel with ``title`` in its top-left corner, white on a dark box so that
    it reads on any panel."""
    out = image.copy()
    (width, height), _ = cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 2)
    cv2.rectangle(out, (4, 4), (12 + width, 12 + height), BACKGROUND, cv2.FILLED)
    cv2.putText(out, title, (8, 8 + height), cv2.FONT_HERSHEY_SIMPLEX, 0.6, TEXT, 2, cv2.LINE_AA)
    return out


def render_points(
    points: np.ndarray, colors: np.ndarray, focal: float, yaw_deg: float, size: tuple[int, int]
) -> np.ndarray:
    """H x W x 3 points (camera frame, NaN = none) seen by a camera of focal length ``focal``
    turned by ``yaw_deg`` about the vertical axis through the cloud's median depth -> (height,
    width) x 3 uint8 RGB; nearer points hide farther ones, empty pixels are BACKGROUND."""
    height, width = size
    xyz = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    rgb = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    keep = np.isfinite(xyz).all(axis=1)
    xyz, rgb = xyz[keep], rgb[keep]
    image = np.full((height, width, 3), BACKGROUND[::-1], np.uint8)
    if xyz.size == 0:
        return image
    pivot = float(np.median(xyz[:, 2]))
    yaw = np.deg2rad(yaw_deg)
    x, z = xyz[:, 0], xyz[:, 2] - pivot
    xr, zr = np.cos(yaw) * x + np.sin(yaw) * z, -np.sin(yaw) * x + np.cos(yaw) * z + pivot
    front = zr > 1e-3
    u = np.round(focal * xr[front] / zr[front] + width / 2).astype(np.int64)
    v = np.round(focal * xyz[front, 1] / zr[front] + height / 2).astype(np.int64)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    u, v, depth, rgb = u[inside], v[inside], zr[front][inside], rgb[front][inside]
    pixel = v * width + u
    near_first = np.argsort(depth, kind="stable")
    _, first = np.unique(pixel[near_first], return_index=True)  # per pixel, the nearest point
    chosen = near_first[first]
    image.reshape(-1, 3)[pixel[chosen]] = rgb[chosen]
    return image
