# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Synthetic data v2 and its named hard splits, the held-out scenes that selection scores.

``scenes_v2`` is the training distribution built from the measured failures on real pairs:
thin structures in front of repetitive backgrounds, disparities up to 0.3 of the width, curved
surfaces, clutter, and a camera's imperfections. Each hard split turns one of those aspects up
(or, for ``mono``, renders every pair grey) and is held out by its own seed, far from the
training seeds.
"""

from __future__ import annotations

import dataclasses

from .camera import CameraEffects
from .synthetic import HELD_OUT_SEED, SceneSettings, SyntheticStereo

__all__ = ["scenes_v2", "hard_split", "HARD_SPLITS", "SPLIT_SEEDS", "V2_HELD_OUT_SEED"]

V2_HELD_OUT_SEED = HELD_OUT_SEED + 100_000
HARD_SPLITS = ("thin", "repetitive", "large_disparity", "low_texture", "photometric", "mono")
SPLIT_SEEDS = {name: V2_HELD_OUT_SEED + 10_000 * (i + 1) for i, name in enumerate(HARD_SPLITS)}

CAMERA_V2 = CameraEffects(
    zoom=(1.0, 1.3),
    stretch=0.05,
    misalignment=0.3,
    vignetting=0.3,
    eraser=0.2,
    grey=0.3,
    jpeg=0.2,
)


def scenes_v2(height: int = 256, width: int = 384, photo_dir: str | None = None):
    """The v2 training distribution at ``height`` x ``width``; ``photo_dir`` adds photographs."""
    return SceneSettings(
        height=height,
        width=width,
        max_disparity=(8.0, 0.3 * width),
        layers=(4, 12),
        photo_dir=photo_dir,
        repetitive_probability=0.2,
        thin_probability=0.3,
        curved_probability=0.25,
        clutter=(0, 12),
        camera=CAMERA_V2,
    )


def _split_settings(name: str, base: SceneSettings) -> SceneSettings:
    width = base.width
    changes = {
        "thin": dict(thin_probability=0.8, layers=(4, 8)),
        "repetitive": dict(repetitive_probability=0.8),
        "large_disparity": dict(max_disparity=(0.25 * width, 0.3 * width)),
        "low_texture": dict(textureless_probability=0.5, photo_probability=0.3),
        "photometric": dict(
            camera=dataclasses.replace(
                CAMERA_V2, vignetting=1.0, eraser=0.8, jpeg=0.8, misalignment=0.8
            )
        ),
        "mono": dict(camera=dataclasses.replace(CAMERA_V2, grey=1.0)),
    }
    if name not in changes:
        raise ValueError(f"unknown hard split {name!r}; expected one of {HARD_SPLITS}")
    return dataclasses.replace(base, **changes[name])


def hard_split(name: str, count: int, height: int = 256, width: int = 384) -> SyntheticStereo:
    """``count`` held-out scenes of split ``name``, or of the v2 distribution itself for ``v2``
    (bundled photos only, so that every machine scores the same scenes)."""
    base = scenes_v2(height, width)
    if name == "v2":
        return SyntheticStereo(seed=V2_HELD_OUT_SEED, length=count, settings=base)
    return SyntheticStereo(
        seed=SPLIT_SEEDS.get(name, 0), length=count, settings=_split_settings(name, base)
    )
