# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""A camera refinement without its 1/2 step (``camera_refinement_steps`` (n, 0)): d_4 goes to
the camera grid, and what reads d_2 is refused (model/camera_refinement.py)."""

import numpy as np
import pytest
import torch
from model_fixtures import REFINED, tiny_model, train_steps, with_random_outputs
from test_refinement_search import camera_pair

from edgestereo_ros.model import StereoPredictor, load_weights, save_weights
from edgestereo_ros.model.config import preset_config
from edgestereo_ros.model.layers import resize_disparity
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.tools.cli import main
from edgestereo_ros.training.prune import pruned
from edgestereo_ros.training.train import set_trainable

torch.set_num_threads(1)

QUARTER = dict(REFINED, camera_refinement_steps=(1, 0))


@pytest.mark.parametrize("steps", [(0, 1), (1, -1), (2,)])
def test_step_counts_outside_the_range_are_refused(steps):
    with pytest.raises(ValueError, match=r"at 1/4, at least 1, and at 1/2, 0 or more"):
        preset_config("lite", camera_refinement_steps=steps)


@pytest.mark.parametrize(
    "reader",
    [
        dict(convex_upsampling=4),
        dict(confidence_head=4),
        dict(convex_upsampling=4, confidence_head=4),
    ],
)
def test_what_reads_d_2_is_refused_without_a_half_step(reader):
    with pytest.raises(ValueError, match="has no 1/2 step: set") as error:
        tiny_model(**QUARTER, **reader)
    assert all(name in str(error.value) for name in reader)


def test_the_camera_output_is_d_4_upsampled_and_training_sees_it_alone():
    model = with_random_outputs(tiny_model(**QUARTER), seed=5)
    assert model.camera_refinement.block_half is None
    assert not any(".block_half." in name for name in model.state_dict())
    left, right = torch.rand(2, 1, 3, 96, 160)
    small = left[..., ::2, ::2], right[..., ::2, ::2]
    with torch.no_grad():
        out = model.train()(*small, left, right)
        served = model.eval()(*small, left, right).disparity
    assert [tuple(d.shape[-2:]) for d in out.refinements] == [(24, 40)]
    expected = resize_disparity(out.refinements[0], (96, 160)).clamp(min=0.0)
    torch.testing.assert_close(served, expected)
    assert served.abs().max() > 1.0


def test_traced_matches_eager_without_a_half_step():
    model = with_random_outputs(tiny_model(**QUARTER, step_median=3), seed=2)
    left, right = camera_pair(8, 80, 144)
    eager = make_predictor("eager", model, inference_scale=0.5).predict(left, right)
    traced = make_predictor("trace", model, inference_scale=0.5).predict(left, right)
    assert eager[0].shape == left.shape[:2]
    np.testing.assert_allclose(traced[0], eager[0], atol=1e-3)


def test_phase_4_trains_the_quarter_step_and_lowers_its_loss():
    torch.manual_seed(0)
    model = with_random_outputs(tiny_model(**QUARTER)).train()
    params = set_trainable(model, 4, freeze_backbone=False)
    before = model.camera_refinement.block_quarter.out.weight.detach().clone()
    losses = train_steps(model, params, 4, (64, 128), lr=3e-3)
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3
    assert not torch.equal(model.camera_refinement.block_quarter.out.weight, before)


def test_prune_without_the_half_step_keeps_the_rest_and_serves_a_confidence(tmp_path, capsys):
    source = with_random_outputs(tiny_model(**REFINED, confidence_head=4), seed=3)
    path = save_weights(source, tmp_path / "fast.safetensors", {"phase": "4"})
    out = tmp_path / "quarter.safetensors"
    assert main(["prune", str(path), str(out), "--no-half-step"]) == 0
    assert "without the 1/2 step" in capsys.readouterr().out
    cut, meta = load_weights(out)
    assert cut.config == pruned(source, half_step=False).config
    assert cut.config.camera_refinement_steps == (1, 0) and cut.config.confidence_head == 0
    own = source.state_dict()
    assert all(torch.equal(tensor, own[name]) for name, tensor in cut.state_dict().items())
    assert meta["pruned_from"] == "fast.safetensors"
    left, right = camera_pair(8)
    disparity, _, confidence = StereoPredictor.from_pretrained(out, 1).predict(
        left, right, confidence=True
    )
    # no head: the spread ranking, in (0, 1]
    assert confidence.shape == left.shape[:2] and 0.0 < confidence.min() <= confidence.max() <= 1
    assert np.isfinite(disparity).all() and disparity.max() > 1.0
