# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The synthetic scene generator: geometry, labels, determinism."""

import numpy as np
import pytest
import torch

from edgestereo_ros.data.synthetic import (
    SceneSettings,
    SyntheticStereo,
    _largest_disparity,
    render_scene,
    write_dataset,
)
from edgestereo_ros.data.textures import PHOTO_NAMES, photo_textures
from edgestereo_ros.model.residual_pyramid import warp_right_to_left

CLEAN = SceneSettings(height=128, width=256, photometric=False)


@pytest.mark.parametrize("index", range(4))
def test_warping_right_by_the_label_reproduces_left_outside_occlusions(index):
    scene = render_scene(3, index, CLEAN)
    left = torch.from_numpy(scene["left"]).permute(2, 0, 1)[None].float()
    right = torch.from_numpy(scene["right"]).permute(2, 0, 1)[None].float()
    warped = warp_right_to_left(right, torch.from_numpy(scene["disparity"])[None, None])
    error = (warped - left).abs().mean(dim=1)[0].numpy()
    # away from occlusions and layer boundaries (where bilinear sampling mixes two layers)
    near_edge = np.zeros_like(scene["edge"], dtype=bool)
    for dy in (-1, 0, 1):
        for dx in (-2, -1, 0, 1, 2):
            near_edge |= np.roll(scene["edge"], (dy, dx), axis=(0, 1)) > 0
    keep = (scene["occlusion"] == 0) & ~near_edge
    assert keep.mean() > 0.5
    assert np.median(error[keep]) < 3.0  # intensity levels out of 255
    assert np.percentile(error[keep], 90) < 20.0
    # the occlusion map means something
    assert np.median(error[scene["occlusion"] > 0]) > np.median(error[keep])


def test_scene_contents_and_ranges():
    scene = render_scene(0, 1, SceneSettings(height=128, width=192))
    assert scene["left"].shape == scene["right"].shape == (128, 192, 3)
    assert scene["left"].dtype == np.uint8
    assert scene["disparity"].shape == (128, 192) and scene["disparity"].dtype == np.float32
    assert np.all(scene["disparity"] >= 0) and scene["disparity"].max() <= 90 * 1.3
    assert set(np.unique(scene["edge"])) <= {0.0, 1.0} and scene["edge"].mean() > 0.005
    assert not np.array_equal(scene["left"], scene["right"])


def test_a_log_uniform_range_keeps_small_disparities_common():
    wide = SceneSettings(max_disparity=(10.0, 160.0))
    rng = np.random.default_rng(0)
    uniform = np.array([_largest_disparity(rng, wide) for _ in range(4000)])
    log_wide = SceneSettings(max_disparity=(10.0, 160.0), range_prior="log-uniform")
    log = np.array([_largest_disparity(rng, log_wide) for _ in range(4000)])
    assert 10.0 <= log.min() and log.max() <= 160.0
    assert np.median(log) == pytest.approx(40.0, rel=0.08)  # the range's geometric mean
    assert np.median(uniform) == pytest.approx(85.0, rel=0.05)
    # each octave (10-20, 20-40, 40-80, 80-160) holds about a quarter of the scenes
    octaves = np.histogram(log, bins=[10, 20, 40, 80, 160])[0] / len(log)
    np.testing.assert_allclose(octaves, 0.25, atol=0.03)


def test_an_unknown_range_prior_is_refused():
    with pytest.raises(ValueError, match="range_prior 'normal'"):
        render_scene(0, 0, SceneSettings(height=64, width=128, range_prior="normal"))


def test_deterministic_by_seed_and_index():
    a, b = render_scene(5, 9), render_scene(5, 9)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(render_scene(5, 10)["left"], a["left"])
    assert not np.array_equal(render_scene(6, 9)["left"], a["left"])


def test_dataset_interface():
    data = SyntheticStereo(seed=1, length=5, height=128, width=192)
    assert len(data) == 5
    with pytest.raises(IndexError):
        data[5]
    np.testing.assert_array_equal(data[4]["left"], render_scene(1, 4, data.settings)["left"])


def test_motorcycle_is_never_a_texture():
    assert "stereo_motorcycle" not in PHOTO_NAMES
    import skimage.data

    left, _, _ = skimage.data.stereo_motorcycle()
    assert not any(p.shape == left.shape and np.array_equal(p, left) for p in photo_textures())


def test_write_dataset(tmp_path):
    import cv2

    out = write_dataset(
        tmp_path / "syn", count=2, seed=0, settings=SceneSettings(height=64, width=128)
    )
    left = cv2.imread(str(out / "left" / "000001.png"))[..., ::-1]
    np.testing.assert_array_equal(
        left, render_scene(0, 1, SceneSettings(height=64, width=128))["left"]
    )
    assert np.load(out / "disparity" / "000000.npy").shape == (64, 128)
