# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Synthetic data v2: each aspect (surfaces, thin structures, tiling, large disparities, camera
effects, hard splits, the photo cache) does what it claims, on rendered scenes."""

import dataclasses

import cv2
import numpy as np
import pytest
import torch

from edgestereo_ros.data.camera import CameraEffects, apply_camera_effects
from edgestereo_ros.data.photo_cache import (
    PhotoCacheError,
    _average_hash,
    _readable_photo,
    _seen,
    load_photo_dir,
)
from edgestereo_ros.data.shapes import _THIN, THIN_KINDS, thin_mask
from edgestereo_ros.data.splits import HARD_SPLITS, hard_split, scenes_v2
from edgestereo_ros.data.surfaces import Surface, curved_surface
from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.data.textures import photo_textures, tiled_texture
from edgestereo_ros.model.residual_pyramid import warp_right_to_left

SMALL = dict(height=128, width=192)


def _warp_error(scene: dict) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel |left - right warped by the label| and the pixels where it must be small."""
    left = torch.from_numpy(scene["left"]).permute(2, 0, 1)[None].float()
    right = torch.from_numpy(scene["right"]).permute(2, 0, 1)[None].float()
    warped = warp_right_to_left(right, torch.from_numpy(scene["disparity"])[None, None])
    near_edge = cv2.dilate(scene["edge"], np.ones((3, 5), np.uint8)) > 0
    return (warped - left).abs().mean(dim=1)[0].numpy(), (scene["occlusion"] == 0) & ~near_edge


@pytest.mark.parametrize("camera", [CameraEffects(), CameraEffects(zoom=(1.1, 1.3), stretch=0.05)])
def test_curved_thin_and_zoomed_scenes_are_geometrically_exact(camera):
    settings = dataclasses.replace(
        scenes_v2(**SMALL), photometric=False, camera=camera, curved_probability=1.0
    )
    for index in range(3):
        error, keep = _warp_error(render_scene(1, index, settings))
        assert keep.mean() > 0.3
        assert np.median(error[keep]) < 2.0


def test_curved_surface_inverse_solves_the_right_view_equation():
    rng = np.random.default_rng(0)
    for _ in range(10):
        surface = curved_surface(rng, (30.0, 0.05, 0.02), 128, 256)
        assert surface.curved
        ys, xr = np.mgrid[0:128, 0:256].astype(np.float32)
        xl = surface.source_x(xr, ys).astype(np.float64)
        np.testing.assert_allclose(xl - surface.disparity(xl, ys), xr, atol=1e-2)
    plane = Surface(20.0, 0.1, 0.0)
    np.testing.assert_allclose(plane.source_x(np.array([0.0]), np.array([0.0])), [20 / 0.9])


@pytest.mark.parametrize("kind", THIN_KINDS)
def test_every_thin_kind_draws_a_thin_structure(kind):
    rng = np.random.default_rng(3)
    mask = np.zeros((256, 384), np.uint8)
    _THIN[kind](rng, mask)
    assert mask.sum() > 100
    # thin: no pixel lies deeper than 9 px inside, except a wheel's hub
    depth = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    assert np.percentile(depth[mask > 0], 95) <= 9.0


def test_thin_mask_draws_a_kind_at_random():
    masks = [thin_mask(np.random.default_rng(i), 128, 192) for i in range(8)]
    assert all(m.any() for m in masks)
    assert len({m.tobytes() for m in masks}) == 8


def _repeats(image: np.ndarray) -> int:
    """How many places (8+ px apart) match the central 16 x 16 patch with NCC > 0.8."""
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    h, w = grey.shape
    patch = grey[h // 2 - 8 : h // 2 + 8, w // 2 - 8 : w // 2 + 8]
    score = cv2.matchTemplate(grey, patch, cv2.TM_CCOEFF_NORMED)
    peaks = (score > 0.8) & (score == cv2.dilate(score, np.ones((8, 8), np.uint8)))
    return int(peaks.sum())


def test_tiled_texture_repeats_its_tile():
    photo = photo_textures()[0]
    tiled = [tiled_texture(np.random.default_rng(i), 128, 256, photo) for i in range(4)]
    assert min(_repeats(t) for t in tiled) >= 3
    assert _repeats(np.ascontiguousarray(photo[:128, :256])) == 1


def test_v2_reaches_large_disparities_and_the_large_split_always_does():
    settings = scenes_v2(**SMALL)
    maxima = [render_scene(2, i, settings)["disparity"].max() for i in range(16)]
    assert np.mean(np.array(maxima) > 0.25 * SMALL["width"]) > 0.3
    split = hard_split("large_disparity", 4, **SMALL)
    assert all(split[i]["disparity"].max() > 0.22 * SMALL["width"] for i in range(4))


def _clean_scene() -> dict:
    return render_scene(0, 0, SceneSettings(photometric=False, **SMALL))


def test_camera_effects_each_change_what_they_name():
    scene = _clean_scene()
    rng = lambda: np.random.default_rng(7)  # noqa: E731
    grey = apply_camera_effects(rng(), scene, CameraEffects(grey=1.0))
    assert np.array_equal(grey["left"][..., 0], grey["left"][..., 2])
    assert np.array_equal(grey["disparity"], scene["disparity"])
    jpeg = apply_camera_effects(rng(), scene, CameraEffects(jpeg=1.0))
    diff = np.abs(jpeg["left"].astype(float) - scene["left"])
    assert 0 < diff.mean() < 12
    erased = apply_camera_effects(rng(), scene, CameraEffects(eraser=1.0))
    assert np.array_equal(erased["left"], scene["left"])
    assert (erased["right"] != scene["right"]).any(axis=2).mean() > 0.01
    shifted = apply_camera_effects(rng(), scene, CameraEffects(misalignment=1.0))
    assert np.array_equal(shifted["left"], scene["left"])
    (dx, dy), _ = cv2.phaseCorrelate(
        cv2.cvtColor(scene["right"], cv2.COLOR_RGB2GRAY).astype(np.float64),
        cv2.cvtColor(shifted["right"], cv2.COLOR_RGB2GRAY).astype(np.float64),
    )
    assert abs(dx) < 0.2 and 0.05 < abs(dy) <= 1.05
    vignette = apply_camera_effects(rng(), scene, CameraEffects(vignetting=1.0))
    ratio = vignette["left"].astype(float) / np.maximum(scene["left"], 1)
    assert ratio[:8, :8].mean() < ratio[60:68, 92:100].mean()


def test_zoom_scales_the_disparity_with_the_image():
    scene = _clean_scene()
    zoomed = apply_camera_effects(np.random.default_rng(5), scene, CameraEffects(zoom=(1.5, 1.5)))
    assert zoomed["left"].shape == scene["left"].shape
    error, keep = _warp_error(zoomed)
    unscaled, _ = _warp_error({**zoomed, "disparity": zoomed["disparity"] / 1.5})
    assert np.median(error[keep]) < 1.0
    assert unscaled[keep].mean() > 4 * error[keep].mean()


def test_hard_splits_are_fixed_distinct_and_named():
    firsts = {}
    for name in ("v2",) + HARD_SPLITS:
        a, b = hard_split(name, 2, **SMALL)[0], hard_split(name, 2, **SMALL)[0]
        assert np.array_equal(a["left"], b["left"])
        firsts[name] = a["left"].tobytes()
    assert len(set(firsts.values())) == len(firsts)
    mono = hard_split("mono", 2, **SMALL)[1]
    assert np.array_equal(mono["left"][..., 0], mono["left"][..., 1])
    with pytest.raises(ValueError, match="thin"):
        hard_split("sky", 2)


def test_photo_directory_and_the_cache_filters(tmp_path):
    with pytest.raises(PhotoCacheError, match=str(tmp_path)):
        load_photo_dir(tmp_path)
    photo = photo_textures()[4][..., ::-1]  # BGR, as OpenCV writes
    cv2.imwrite(str(tmp_path / "a.png"), photo)
    (tmp_path / "notes.txt").write_text("not an image")
    loaded = load_photo_dir(tmp_path)
    assert len(loaded) == 1 and np.array_equal(loaded[0], photo[..., ::-1])
    settings = dataclasses.replace(scenes_v2(**SMALL), photo_dir=str(tmp_path))
    assert render_scene(0, 0, settings)["left"].shape == (128, 192, 3)
    # one image at two resolutions hashes alike; a normal map and a flat sheet are refused
    assert _seen(_average_hash(cv2.resize(photo, None, fx=0.5, fy=0.5)), [_average_hash(photo)])
    assert not _seen(_average_hash(photo), [_average_hash(photo_textures()[0][..., ::-1])])
    normal = np.full((300, 300, 3), (250, 128, 128), np.uint8)
    normal[::2] = (230, 120, 140)
    cv2.imwrite(str(tmp_path / "n.png"), normal)
    assert _readable_photo(tmp_path / "n.png", 256) is None
    sheet = np.full((300, 300, 3), 60, np.uint8)
    sheet[100:150, 100:150] = photo[:50, :50]
    cv2.imwrite(str(tmp_path / "s.png"), sheet)
    assert _readable_photo(tmp_path / "s.png", 256) is None
    assert _readable_photo(tmp_path / "a.png", 256) is not None


def test_training_reads_v2_with_a_photo_directory(tmp_path):
    from edgestereo_ros.training.data import training_pairs

    cv2.imwrite(str(tmp_path / "p.png"), photo_textures()[2][..., ::-1])
    data = training_pairs("synthetic-v2", 5, (128, 192), str(tmp_path))
    sample = data[0]
    assert sample["left"].shape == (3, 128, 192) and sample["disparity"].shape == (1, 128, 192)
    assert data.dataset.settings.photo_dir == str(tmp_path)
    assert data.dataset.settings.max_disparity == (8.0, 0.3 * 192)


def test_the_mix_alternates_original_and_v2_scenes():
    from edgestereo_ros.training.data import training_pairs

    data = training_pairs("synthetic-mix", 7, (128, 192))
    original, v2 = data.datasets
    assert original.dataset.settings.thin_probability == 0.0
    assert v2.dataset.settings.thin_probability > 0.0
    np.testing.assert_array_equal(data[0]["left"].numpy(), original[0]["left"].numpy())
    np.testing.assert_array_equal(data[3]["left"].numpy(), v2[1]["left"].numpy())


def test_a_disparity_range_sets_both_generators_of_the_mix():
    from edgestereo_ros.training.data import training_pairs

    default = training_pairs("synthetic", 7, (128, 192))
    data = training_pairs("synthetic-mix", 7, (128, 192), max_disparity=(60.0, 70.0))
    assert all(d.dataset.settings.max_disparity == (60.0, 70.0) for d in data.datasets)
    largest = [float(data[i]["disparity"].max()) for i in range(6)]
    assert min(largest) >= 50.0  # the original generator's 10-80 px draws went below 30 here
    assert min(float(default[i]["disparity"].max()) for i in range(6)) < 30.0
