# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Widening the camera refinement's local costs (``--refinement-radii``, training/train.py): the
grown network starts as the one it came from."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from model_fixtures import REFINED, tiny_model, with_random_outputs
from test_refinement_search import camera_pair

from edgestereo_ros.model import StereoPredictor, load_weights, save_weights
from edgestereo_ros.training import train as train_module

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
