# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Per-pixel confidence: the head, its fallback, its loss and training phase 6
(model/confidence.py)."""

import numpy as np
import pytest
import torch
from model_fixtures import (
    REFINED,
    motorcycle_quarter,
    tiny_model,
    train_steps,
    train_tiny_phase,
    with_random_outputs,
)

from edgestereo_ros.model import EdgeStereo, StereoPredictor, load_weights, save_weights
from edgestereo_ros.model.confidence import local_max, spread_confidence
from edgestereo_ros.model.losses import confidence_loss
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.model.traced import TracedEdgeStereo
from edgestereo_ros.stereo.invalidation import discontinuities
from edgestereo_ros.training.train import set_trainable, with_confidence_head

torch.set_num_threads(1)
HEAD = dict(REFINED, confidence_head=4)


@pytest.fixture(scope="module")
def pair():
    return motorcycle_quarter()


def with_trained_head(seed=0):
    return with_random_outputs(tiny_model(**HEAD), seed).eval()


def test_predict_with_confidence_returns_a_map_in_0_1_at_the_input_size(pair):
    predictor = StereoPredictor(with_trained_head(), inference_scale=0.5)
    disparity, edge, confidence = predictor.predict(*pair, confidence=True)
    assert predictor.confidence_source == "head"
    assert confidence.shape == disparity.shape == pair[0].shape[:2]
    assert confidence.dtype == np.float32
    assert 0.0 <= confidence.min() < confidence.max() <= 1.0
    # asking for it leaves the disparity as it was
    assert np.array_equal(disparity, predictor.predict(*pair)[0])


def test_the_traced_head_gives_what_the_eager_head_gives(pair):
    model = with_trained_head()
    eager = StereoPredictor(model, inference_scale=0.5).predict(*pair, confidence=True)
    traced = StereoPredictor(TracedEdgeStereo(model), inference_scale=0.5)
    for _ in range(2):
        again = traced.predict(*pair, confidence=True)
        assert np.abs(again[2] - eager[2]).max() < 1e-4
    assert len(traced.predict(*pair)) == 2


def test_weights_without_a_head_rank_by_the_disparity_spread(pair):
    shipped, _ = load_weights(DEFAULT_WEIGHTS)
    headless = EdgeStereo(shipped.config.replace(confidence_head=0))
    headless.load_state_dict(shipped.state_dict(), strict=False)
    predictor = StereoPredictor(headless.eval())
    disparity, _, confidence = predictor.predict(*pair, confidence=True)
    assert predictor.confidence_source == "spread"
    # the least confident pixels are the ones max_disparity_spread 2 marks
    marked = discontinuities(disparity, 2.0)
    assert 0 < marked.mean() < 0.5
    assert confidence[marked].max() < confidence[~marked].min() + 1e-6


def test_without_the_refinement_the_head_has_no_cues_and_the_spread_answers(pair):
    predictor = StereoPredictor(with_trained_head(), inference_scale=0.5)
    predictor.refines_on_camera_grid = False
    assert predictor.confidence_source == "spread"
    disparity, _, confidence = predictor.predict(*pair, confidence=True)
    expected = spread_confidence(torch.from_numpy(disparity)[None, None])[0, 0].numpy()
    assert np.allclose(confidence, expected)


def test_spread_confidence_is_one_on_a_plane_and_low_at_a_step():
    disparity = torch.full((1, 1, 20, 20), 10.0)
    disparity[..., 10:] = 30.0
    confidence = spread_confidence(disparity)[0, 0]
    assert confidence[0, 0] == 1.0 and confidence[19, 19] == 1.0
    assert confidence[:, 9].max() == pytest.approx(1 / 21)


def test_the_confidence_loss_rewards_logits_that_rank_the_errors():
    gt = torch.full((1, 1, 8, 8), 20.0)
    disparity = gt.clone()
    disparity[..., :4] += 2.5  # off by more than 1 px on the left half
    right_half = torch.zeros_like(gt)
    right_half[..., 4:] = 1.0
    good = confidence_loss((right_half - 0.5) * 20, disparity, gt)
    wrong = confidence_loss((0.5 - right_half) * 20, disparity, gt)
    assert good < 0.01 < 5.0 < wrong
    # pixels without ground truth do not count
    gt[..., :4] = 0.0
    assert confidence_loss(torch.full_like(gt, 10.0), disparity, gt) < 1e-3


def test_phase_6_trains_the_head_alone_and_lowers_its_loss():
    torch.manual_seed(0)
    model = with_confidence_head(with_random_outputs(tiny_model(**REFINED)), width=4).train()
    params = set_trainable(model, 6, freeze_backbone=False)
    assert params and all(
        p.requires_grad == n.startswith("confidence_head.") for n, p in model.named_parameters()
    )
    frozen = {n: p.detach().clone() for n, p in model.named_parameters() if not p.requires_grad}
    losses = train_steps(model, params, 6, (64, 128), lr=3e-3)
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3
    assert all(torch.equal(p, frozen[n]) for n, p in model.named_parameters() if n in frozen)


def test_a_confidence_width_replaces_a_head_of_another_width_and_keeps_the_rest():
    model = with_trained_head()  # a head 4 wide
    assert with_confidence_head(model) is model and with_confidence_head(model, 4) is model
    narrow = with_confidence_head(model, 2)
    assert narrow.config.confidence_head == 2 and narrow.config.replace(confidence_head=4) == (
        model.config
    )
    before, after = model.state_dict(), narrow.state_dict()
    assert all(
        torch.equal(before[k], after[k]) for k in after if not k.startswith("confidence_head.")
    )
    assert after["confidence_head.layers.0.weight"].shape[0] == 2
    with pytest.raises(ValueError, match="confidence-width"):
        with_confidence_head(model, 0)


def test_other_phases_leave_the_head_frozen():
    model = tiny_model(**HEAD)
    for phase in (2, 3, 4, 5):
        set_trainable(model, phase, freeze_backbone=False)
        assert not any(
            p.requires_grad for n, p in model.named_parameters() if n.startswith("confidence_")
        )


def test_a_head_travels_in_the_weights_file_and_a_file_without_one_still_loads(tmp_path, pair):
    model = with_trained_head(seed=3)
    path = save_weights(model, tmp_path / "head.safetensors")
    loaded, _ = load_weights(path)
    assert loaded.config.confidence_head == 4
    ours = StereoPredictor(loaded.eval(), inference_scale=0.5).predict(*pair, confidence=True)
    theirs = StereoPredictor(model, inference_scale=0.5).predict(*pair, confidence=True)
    assert np.array_equal(ours[2], theirs[2])
    plain = save_weights(tiny_model(**REFINED), tmp_path / "plain.safetensors")
    assert load_weights(plain)[0].confidence_head is None


def test_a_head_needs_the_camera_refinement():
    with pytest.raises(ValueError, match="confidence_head.*camera refinement"):
        tiny_model(confidence_head=4)


def test_train_phase_6_gives_a_network_without_a_head_one_and_writes_it(tmp_path, pair):
    base, weights = train_tiny_phase(tmp_path, 6, iterations=2)
    predictor = StereoPredictor.from_pretrained(weights, backend="eager")
    assert predictor.confidence_source == "head"
    plain = StereoPredictor.from_pretrained(base, backend="eager")
    # the frozen network's disparity is the base's
    assert np.array_equal(predictor.predict(*pair)[0], plain.predict(*pair)[0])
    assert (tmp_path / "run" / "phase6_log.csv").read_text().count("\n") == 3


def test_local_max_is_max_pool_with_the_edges_replicated():
    values = torch.rand(2, 1, 23, 31)
    for window in (3, 5):
        pooled = torch.nn.functional.max_pool2d(values, window, 1, window // 2)
        assert torch.equal(local_max(values, window), pooled)
