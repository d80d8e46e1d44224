# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Disparity surfaces of synthetic layers: planes, and curved surfaces (bowls, domes, bent walls).

A layer's left-view disparity is d(x, y) = a + b*x + c*y + qx*(x - x0)^2 + qy*(y - y0)^2. The
right view samples the layer's texture at the left-view column x_l solving x_l - d(x_l, y) = x_r:
closed form for a plane, Newton steps otherwise (the surfaces keep |dd/dx| well below 1, so the
map is monotone and the steps converge quadratically).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Surface", "curved_surface"]

NEWTON_STEPS = 5


@dataclass(frozen=True)
class Surface:
    a: float
    b: float
    c: float
    qx: float = 0.0
    qy: float = 0.0
    x0: float = 0.0
    y0: float = 0.0

    @property
    def curved(self) -> bool:
        return self.qx != 0.0 or self.qy != 0.0

    def disparity(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """d at left-view pixels (xs, ys)."""
        d = self.a + self.b * xs + self.c * ys
        if self.curved:
            d = d + self.qx * (xs - self.x0) ** 2 + self.qy * (ys - self.y0) ** 2
        return d

    def source_x(self, xr: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """The left-view column x_l (float32) seen at right-view pixel (xr, ys): x_l - d = xr."""
        plane = ((xr + self.a + self.c * ys) / (1.0 - self.b)).astype(np.float32)
        if not self.curved:
            return plane
        x = plane.astype(np.float64)
        for _ in range(NEWTON_STEPS):
            residual = x - self.disparity(x, ys) - xr
            slope = 1.0 - self.b - 2.0 * self.qx * (x - self.x0)
            x = x - residual / slope
        return x.astype(np.float32)


def curved_surface(
    rng: np.random.Generator, plane: tuple[float, float, float], h: int, w: int
) -> Surface:
    """``plane`` bent into a bowl, a dome or a cylinder (one axis only): the bend changes the
    disparity by up to half its centre value over the canvas and keeps |dd/dx| <= 0.3."""
    a, b, c = plane
    x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
    d_centre = a + b * w / 2 + c * h / 2
    span = max(w, h) ** 2 / 4
    qx, qy = rng.uniform(-0.5, 0.5, 2) * d_centre / span
    if rng.random() < 0.4:  # a cylinder: bent along one axis only
        qx, qy = (qx, 0.0) if rng.random() < 0.5 else (0.0, qy)
    qx = float(np.clip(qx, -0.1 / w, 0.1 / w))  # |2 qx (x - x0)| <= 0.2 over the canvas
    return Surface(a, b, c, qx, float(qy), float(x0), float(y0))
