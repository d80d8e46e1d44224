# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``sgbm_fusion``: StereoSGBM's confident pixels that the images support, over the network's
disparity, on hand-made pairs and on the real Motorcycle pair with the shipped weights."""

import argparse
import json

import cv2
import numpy as np
import pytest
import torch
from skimage.data import stereo_motorcycle

from edgestereo_ros.evaluation.confident_sgbm import confident_sgbm
from edgestereo_ros.evaluation.metrics import disparity_metrics
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS, image_to_tensor
from edgestereo_ros.stereo.fusion import (
    EVIDENCE_WINDOW,
    fuse_confident_sgbm,
    supported_labels,
    window_photometric_error,
)
from edgestereo_ros.stereo.pipeline import OutputSelection, fuse_with_sgbm, run_pair
from edgestereo_ros.tools import bag
from edgestereo_ros.tools.cli import main
from edgestereo_ros.training.self_supervision import photometric_error

torch.set_num_threads(1)
SIZE = (250, 370)  # half of Motorcycle


def _shifted(shift: int, height: int = 64, width: int = 128, seed: int = 3):
    """A random-texture pair whose true disparity is ``shift`` everywhere."""
    texture = np.random.default_rng(seed).integers(0, 256, (height, width + shift, 3), np.uint8)
    return np.ascontiguousarray(texture[:, :width]), np.ascontiguousarray(texture[:, shift:])


@pytest.fixture(scope="module")
def motorcycle():
    left, right, gt = stereo_motorcycle()
    small = [cv2.resize(im, SIZE[::-1], interpolation=cv2.INTER_AREA) for im in (left, right)]
    gt = cv2.resize(gt, SIZE[::-1], interpolation=cv2.INTER_NEAREST) / 2.0
    return small[0], small[1], gt


@pytest.fixture(scope="module")
def predictor():
    return StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, num_threads=1, backend="eager")


@pytest.mark.parametrize("mono", [False, True])
def test_window_photometric_error_is_the_training_losss_error(motorcycle, predictor, mono):
    left, right, _ = motorcycle
    if mono:
        left, right = (cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in (left, right))
    disparity = predictor.predict(left, right)[0]
    with torch.no_grad():
        error, _ = photometric_error(
            image_to_tensor(left), image_to_tensor(right), torch.from_numpy(disparity)[None, None]
        )
    expected = cv2.blur(error[0, 0].numpy(), (EVIDENCE_WINDOW, EVIDENCE_WINDOW))
    np.testing.assert_allclose(
        window_photometric_error(left, right, disparity), expected, atol=1e-4
    )


def test_labels_that_disagree_with_the_base_are_kept_only_with_photometric_support():
    left, right = _shifted(4)
    truth = np.full((64, 128), 4.0, np.float32)
    wrong = truth.copy()
    wrong[20:40, 40:60] = 12.0
    labels = wrong.copy()
    labels[0:5, 100:110] = np.nan
    kept = np.isfinite(supported_labels(left, right, labels, truth))  # wrong labels in the block
    assert not kept[24:36, 44:56].any() and kept[45:, :].all() and not kept[0:5, 100:110].any()
    kept = np.isfinite(supported_labels(left, right, truth, wrong))  # the base wrong in the block
    assert kept.all()


def test_fusion_corrects_a_wrong_network_where_sgbm_is_sure():
    left, right = _shifted(8)
    network = np.full((64, 128), 3.0, np.float32)
    fused = fuse_confident_sgbm(network, left, right, 32)
    sgbm = confident_sgbm(left, right, 32)
    taken = fused != network
    np.testing.assert_array_equal(fused[taken], sgbm[taken])
    # SGBM matches no left pixel within num_disparities of the left border, and its right-view
    # run none whose match lies that close to the right border: the network stays there
    inside = slice(32, 128 - 32 + 8)
    assert not taken[:, :32].any() and taken[:, inside].mean() > 0.9
    assert np.mean(np.abs(fused[:, inside] - 8.0) <= 1.0) > 0.9


def test_without_confident_pixels_the_network_stays():
    blank = np.full((64, 128, 3), 128, np.uint8)
    network = np.random.default_rng(0).uniform(0, 20, (64, 128)).astype(np.float32)
    np.testing.assert_array_equal(fuse_confident_sgbm(network, blank, blank, 32), network)


def test_a_range_beyond_the_image_is_cut_to_what_sgbm_can_match():
    left, right = _shifted(8, width=40)
    network = np.full((64, 40), 3.0, np.float32)
    np.testing.assert_array_equal(
        fuse_confident_sgbm(network, left, right, 1024),
        fuse_confident_sgbm(network, left, right, 32),
    )
    narrow = np.full((64, 16), 3.0, np.float32)
    np.testing.assert_array_equal(
        fuse_confident_sgbm(narrow, left[:, :16], right[:, :16], 16), narrow
    )


def test_mono_uint16_and_float_images_fuse_as_their_uint8_grey():
    left, right = (cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in _shifted(6))
    network = np.full((64, 128), 2.0, np.float32)
    expected = fuse_confident_sgbm(network, left, right, 32)
    assert (expected != network).mean() > 0.5
    for convert in (
        lambda image: image[..., None],
        lambda image: image.astype(np.uint16) * 257,
        lambda image: image.astype(np.float32) / 255.0,
    ):
        fused = fuse_confident_sgbm(network, convert(left), convert(right), 32)
        np.testing.assert_array_equal(fused, expected)


def test_fusion_is_closer_to_the_truth_on_motorcycle(motorcycle, predictor):
    left, right, gt = motorcycle
    network = predictor.predict(left, right)[0]
    fused = fuse_with_sgbm(predictor, network, left, right)
    before, after = disparity_metrics(network, gt), disparity_metrics(fused, gt)
    assert after.epe < 0.95 * before.epe and after.bad3 < before.bad3


def test_the_pipeline_fuses_and_times_it_when_asked(motorcycle, predictor):
    left, right, _ = motorcycle
    plain = run_pair(predictor, left, right, None, OutputSelection())
    fused = run_pair(predictor, left, right, None, OutputSelection(sgbm_fusion=True))
    assert "sgbm_fusion" not in plain.timings_ms and fused.timings_ms["sgbm_fusion"] > 0
    np.testing.assert_array_equal(
        fused.disparity, fuse_with_sgbm(predictor, plain.disparity, left, right)
    )
    assert 0.05 < np.mean(fused.disparity != plain.disparity) < 0.95
    with pytest.raises(ValueError, match="sgbm_num_disparities .* multiple of 16, got 40"):
        OutputSelection(sgbm_fusion=True, sgbm_num_disparities=40)


def test_eval_and_infer_take_the_fusion(tmp_path, capsys):
    out = tmp_path / "eval.json"
    args = ["--dataset", "motorcycle", "--threads", "1", "--json", str(out)]
    assert main(["eval", "--sgbm-fusion", *args]) == 0
    assert "EdgeStereo lite + SGBM fusion" in capsys.readouterr().out
    tables = json.loads(out.read_text())
    assert tables["sgbm_fusion"] is True
    fused, sgbm = tables["tables"][0]["methods"]
    assert fused["method"].endswith("+ SGBM fusion") and sgbm["method"] == "StereoSGBM_3WAY"
    assert fused["epe"] < sgbm["epe"]
    infer = ["infer", "--example", "motorcycle", "--out", str(tmp_path / "infer"), "--sgbm-fusion"]
    assert main(infer) == 0
    assert "+ SGBM fusion" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(infer + ["--sgbm-num-disparities", "40"])
    assert "expected 0 or a multiple of 16, got 40" in capsys.readouterr().err


def test_the_bag_commands_flags_reach_its_pipeline():
    parser = argparse.ArgumentParser()
    bag.add_arguments(parser)
    topics = ["in.db3", "out", "--left", "/left/image_rect", "--right", "/right/image_rect"]
    plain = bag.bag_job(parser.parse_args(topics)).selection
    assert not plain.sgbm_fusion and plain.sgbm_num_disparities == 0
    args = parser.parse_args(topics + ["--sgbm-fusion", "--sgbm-num-disparities", "64"])
    selection = bag.bag_job(args).selection
    assert selection.sgbm_fusion and selection.sgbm_num_disparities == 64
