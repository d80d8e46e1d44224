# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Growing the camera refinement (training/train.py): wider local costs (``--refinement-radii``),
deeper features at 1/2 (``--refinement-half-depth``) and wider 1/2 blocks
(``--refinement-half-width``); a grown network starts as the one it came from."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch
from model_fixtures import REFINED, tiny_model, with_random_outputs
from test_refinement_search import camera_pair

from edgestereo_ros.model import StereoPredictor, load_weights, save_weights
from edgestereo_ros.model.config import preset_config
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.training import train as train_module
from edgestereo_ros.training.train import set_trainable

torch.set_num_threads(1)

BASE = dict(
    REFINED,
    camera_refinement_radii=(2, 1),
    camera_refinement_steps=(2, 2),
    camera_refinement_search=12,
    confidence_head=4,
    convex_upsampling=4,
)


@pytest.mark.parametrize("radii", [(2, 3), (4, 2)], ids=["half wider", "both wider"])
def test_a_widened_refinement_predicts_what_it_grew_from(tmp_path, radii):
    base = with_random_outputs(tiny_model(**BASE), seed=5)
    grown = train_module.with_refinement_radii(base, radii)
    assert grown.config.camera_refinement_radii == radii
    half_block = grown.camera_refinement.block_half.body[0][0].weight
    assert half_block.shape[1] == base.camera_refinement.block_half.body[0][0].weight.shape[1] + (
        2 * (radii[1] - 1)
    )
    left, right = camera_pair(8)
    # equal up to float summation order: the zero channels join the convolutions' sums
    for a, b in zip(
        StereoPredictor(grown, inference_scale=0.5).predict(left, right, confidence=True),
        StereoPredictor(base, inference_scale=0.5).predict(left, right, confidence=True),
    ):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-4)
    loaded, _ = load_weights(save_weights(grown, tmp_path / "grown.safetensors"))
    assert train_module.with_refinement_radii(loaded, radii) is loaded


def test_the_new_shifts_are_read_once_trained():
    """Off zero, the new outer shifts change the 1/2 step's output: the costs reach them."""
    grown = train_module.with_refinement_radii(with_random_outputs(tiny_model(**BASE)), (2, 3))
    first = grown.camera_refinement.block_half.body[0][0].weight
    half = BASE["camera_refinement"][0]
    outer = [half, half + 1, half + 5, half + 6]  # shifts -3, -2, +2, +3 of 2 r + 1 = 7
    assert torch.count_nonzero(first[:, outer]) == 0
    left, right = camera_pair(8)
    before = StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0]
    with torch.no_grad():
        first[:, outer] = 0.5
    after = StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0]
    assert np.abs(after - before).max() > 1e-3


def test_radii_only_widen():
    base = tiny_model(**BASE)
    with pytest.raises(ValueError, match="--refinement-radii 1 1: .* radii 2 1 and can only widen"):
        train_module.with_refinement_radii(base, (1, 1))
    assert train_module.with_refinement_radii(base, (2, 1)) is base


def test_deeper_half_features_predict_what_they_grew_from_traced_too(tmp_path):
    base = with_random_outputs(tiny_model(**BASE), seed=6)
    grown = train_module.with_refinement_half_depth(base, 3)
    assert len(grown.camera_refinement.features_half_blocks) == 2
    left, right = camera_pair(8)
    expected = make_predictor("eager", base).predict(left, right)[0]
    for backend in ("eager", "trace"):
        got = make_predictor(backend, grown).predict(left, right)[0]
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-4)
    loaded, _ = load_weights(save_weights(grown, tmp_path / "grown.safetensors"))
    assert loaded.config.camera_refinement_half_depth == 3
    assert train_module.with_refinement_half_depth(loaded, 3) is loaded


def test_phase_4_trains_the_new_half_blocks_and_they_change_f_2():
    grown = train_module.with_refinement_half_depth(with_random_outputs(tiny_model(**BASE)), 2)
    trainable = set(map(id, set_trainable(grown, 4, freeze_backbone=False)))
    block = grown.camera_refinement.features_half_blocks[0]
    assert {id(p) for p in block.parameters()} <= trainable
    left, right = camera_pair(8)
    before = StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0]
    with torch.no_grad():
        block.out.weight.normal_(0.0, 0.2)
    after = StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0]
    assert np.abs(after - before).max() > 1e-3


def test_half_depth_only_grows_and_is_at_least_one():
    base = tiny_model(**BASE, camera_refinement_half_depth=2)
    with pytest.raises(ValueError, match="--refinement-half-depth 1: .* 2 stages and can only"):
        train_module.with_refinement_half_depth(base, 1)
    with pytest.raises(ValueError, match="camera_refinement_half_depth must be >= 1"):
        preset_config("lite", camera_refinement_half_depth=0)


def test_wider_half_blocks_predict_what_they_grew_from_and_read_their_new_channels(tmp_path):
    base = with_random_outputs(tiny_model(**BASE), seed=7)
    grown = train_module.with_refinement_half_width(base, 12)
    assert grown.config.camera_refinement == (*BASE["camera_refinement"][:3], 12)
    for block in (grown.camera_refinement.block_half, *grown.camera_refinement.steps_half):
        assert block.body[0][0].weight.shape[0] == 12 and block.out.weight.shape[1] == 12
        assert torch.count_nonzero(block.out.weight[:, 4:]) == 0  # the new channels' outputs
        assert torch.count_nonzero(block.body[0][0].weight[4:]) > 0  # their inputs: He init
    left, right = camera_pair(8)
    expected = make_predictor("eager", base).predict(left, right)[0]
    for backend in ("eager", "trace"):
        got = make_predictor(backend, grown).predict(left, right)[0]
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-4)
    with torch.no_grad():
        grown.camera_refinement.block_half.out.weight[:, 4:].normal_(0.0, 0.2)
    moved = make_predictor("eager", grown).predict(left, right)[0]
    assert np.abs(moved - expected).max() > 1e-3  # once trained, the new channels count
    loaded, _ = load_weights(save_weights(grown, tmp_path / "grown.safetensors"))
    assert train_module.with_refinement_half_width(loaded, 12) is loaded


def test_half_width_only_widens_and_needs_a_camera_refinement():
    base = tiny_model(**BASE)
    with pytest.raises(ValueError, match="--refinement-half-width 2: .* 4 wide and can only widen"):
        train_module.with_refinement_half_width(base, 2)
    with pytest.raises(ValueError, match="--refinement-half-width 8: .*camera_refinement = \\(\\)"):
        train_module.with_refinement_half_width(tiny_model(), 8)


def test_edgestereo_train_grows_the_half_blocks_of_the_file_it_starts_from(tmp_path):
    init = save_weights(tiny_model(**BASE), tmp_path / "init.safetensors")
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    argv = ["--phase", "4", "--init", str(init), "--out", str(tmp_path / "run"), "--crop", "64"]
    argv += ["128", "--batch-size", "1", "--workers", "0", "--eval-every", "0", "--iterations"]
    args = parser.parse_args([*argv, "1", "--refinement-half-width", "6"])
    trained, _ = load_weights(train_module.train_phase(train_module.train_options(args)))
    assert trained.config.camera_refinement[3] == 6
    assert trained.camera_refinement.block_half.body[0][0].weight.shape[0] == 6
