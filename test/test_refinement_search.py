# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The camera refinement's best match over a full-range correlation on 1/4 of the camera
(``camera_refinement_search``, model/camera_refinement.py), and its recipes
scripts/train_refinement_search.sh and scripts/train_refinement_cycles.sh."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from model_fixtures import (
    REFINED,
    assert_rerun_skips,
    run_recipe,
    tiny_model,
    train_steps,
    with_random_outputs,
)
from skimage import data

from edgestereo_ros.model import StereoPredictor, load_weights, save_weights
from edgestereo_ros.model.camera_refinement import SEARCH_UNIT
from edgestereo_ros.model.config import preset_config
from edgestereo_ros.model.correlation import best_match, correlation_1d, unit_features
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.training import train as train_module
from edgestereo_ros.training.train import set_trainable

torch.set_num_threads(1)

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
SCRIPT = SCRIPTS / "train_refinement_search.sh"


def camera_pair(shift: int, height: int = 96, width: int = 160) -> tuple[np.ndarray, ...]:
    """A photograph and the same photograph moved ``shift`` px left in the right view: a pair
    of disparity ``shift`` everywhere the right view sees."""
    rgb = cv2.resize(data.astronaut(), (width + shift, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb[:, :width]), np.ascontiguousarray(rgb[:, shift:])


def test_best_match_finds_the_shift_and_never_looks_outside_the_right_view():
    torch.manual_seed(0)
    right = unit_features(torch.randn(1, 8, 5, 40))
    left = torch.zeros_like(right)
    left[..., 7:] = right[..., :-7]  # f_l(x) = f_r(x - 7)
    index, peak = best_match(left, right, 20)
    assert torch.equal(index[..., 7:], torch.full_like(index[..., 7:], 7.0))
    torch.testing.assert_close(peak[..., 7:], torch.ones_like(peak[..., 7:]))
    assert (index[0, 0] <= torch.arange(40)).all()


def test_best_match_is_the_winner_of_the_cost_volume_across_tiles():
    """The in-place maxima of the row products equal the arg max and max of correlation_1d's
    volume over d <= x, on features of a real photograph wider than one tile."""
    torch.manual_seed(1)
    left_rgb, right_rgb = camera_pair(9, height=24, width=150)
    conv = torch.nn.Conv2d(3, 8, 3, padding=1)
    left, right = (
        unit_features(conv(torch.from_numpy(view).permute(2, 0, 1)[None].float() / 255.0))
        for view in (left_rgb, right_rgb)
    )
    with torch.no_grad():
        index, peak = best_match(left, right, 48)
        volume = correlation_1d(left, right, 48)
    d = torch.arange(49).view(1, -1, 1, 1)
    outside = d > torch.arange(150).view(1, 1, 1, -1)
    expected_peak, expected_index = volume.masked_fill(outside, -torch.inf).max(1, keepdim=True)
    assert torch.equal(index, expected_index.float())
    torch.testing.assert_close(peak, expected_peak)


def test_a_network_grown_by_the_search_predicts_as_its_base(tmp_path):
    base = with_random_outputs(tiny_model(**REFINED, camera_refinement_steps=(2, 1)), seed=3)
    grown = train_module.with_refinement_search(base, 12)
    assert grown.config.camera_refinement_search == 12
    first = grown.camera_refinement.block_quarter.body[0][0].weight
    assert first.shape[1] == base.camera_refinement.block_quarter.body[0][0].weight.shape[1] + 2
    left, right = camera_pair(8)
    # equal up to float summation order: the zero channels join the first convolutions' sums
    np.testing.assert_allclose(
        StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0],
        StereoPredictor(base, inference_scale=0.5).predict(left, right)[0],
        rtol=1e-6,
        atol=1e-4,
    )
    loaded, _ = load_weights(save_weights(grown, tmp_path / "grown.safetensors"))
    assert loaded.config.camera_refinement_search == 12
    assert train_module.with_refinement_search(loaded, 12) is loaded


def test_the_quarter_steps_see_the_best_match_and_its_cost():
    model = with_random_outputs(
        tiny_model(**REFINED, camera_refinement_steps=(2, 1), camera_refinement_search=12)
    ).eval()
    seen = []
    for block in (model.camera_refinement.block_quarter, *model.camera_refinement.steps_quarter):
        block.register_forward_hook(lambda module, inputs, output: seen.append(inputs[0]))
    left, right = camera_pair(24)
    StereoPredictor(model, inference_scale=0.5).predict(left, right)
    first, second = seen
    # the pair's disparity is 24 px, 6 cells of the 1/4 grid, on most of the textured image
    edge = int(model.config.edge)
    match = first[:, -2:-1] * SEARCH_UNIT + first[:, -3 - edge : -2 - edge]
    share = (match[..., 8:].round() == 6).float().mean()
    assert share > 0.8, f"the best match is the true shift on {100 * share:.0f} % only"
    assert first[:, -1].max() <= 1.0 + 1e-5 and first[:, -1].mean() > 0.5
    # the second step sees the same match, as an offset from the first step's estimate
    assert not torch.allclose(second[:, -2], first[:, -2])
    torch.testing.assert_close(second[:, -1], first[:, -1])


def test_traced_backend_matches_eager_with_the_search():
    model = with_random_outputs(tiny_model(**REFINED, camera_refinement_search=12))
    left, right = camera_pair(10, 80, 144)
    eager = make_predictor("eager", model, inference_scale=0.5).predict(left, right)
    traced = make_predictor("trace", model, inference_scale=0.5).predict(left, right)
    np.testing.assert_allclose(traced[0], eager[0], atol=1e-3)


def test_phase_4_trains_the_new_inputs_from_zero():
    torch.manual_seed(1)
    model = train_module.with_refinement_search(with_random_outputs(tiny_model(**REFINED)), 12)
    params = set_trainable(model.train(), 4, freeze_backbone=False)
    train_steps(model, params, 4, (64, 128), lr=3e-3, steps=5)
    weight = model.camera_refinement.block_quarter.body[0][0].weight
    assert weight[:, -2:].abs().sum() > 0


def test_bad_searches_are_refused():
    with pytest.raises(ValueError, match="camera_refinement_search must be 0 or a range > 0"):
        preset_config("lite", camera_refinement_search=-1)
    with pytest.raises(ValueError, match="it feeds the camera refinement"):
        preset_config("lite", camera_refinement=(), camera_refinement_search=8)
    with pytest.raises(ValueError, match="--refinement-search 0: expected a range >= 1"):
        train_module.with_refinement_search(tiny_model(**REFINED), 0)


def test_the_script_gives_the_refinement_the_search_and_trains_it(tmp_path):
    model, meta = run_recipe(SCRIPT, tmp_path, crop=(128, 192))
    assert meta["phase"] == "4" and model.config.camera_refinement_search == 48
    weight = model.camera_refinement.block_quarter.body[0][0].weight
    assert weight[:, -2:].abs().sum() > 0, "the new inputs stayed at zero"


def test_the_cycles_script_trains_each_cycle_from_the_last_and_skips_finished_ones(tmp_path):
    cycles = SCRIPTS / "train_refinement_cycles.sh"
    model, _ = run_recipe(cycles, tmp_path, crop=(128, 192), env={"SEEDS": "3 4"})
    run = tmp_path / "run"
    first, second = (load_weights(run / f"cycle{i}" / "phase4.safetensors")[0] for i in (1, 2))
    assert model.config.camera_refinement_search == 48
    assert (run / "phase4.safetensors").read_bytes() == (
        run / "cycle2" / "phase4.safetensors"
    ).read_bytes()
    weight = [m.camera_refinement.block_quarter.body[0][0].weight for m in (first, second)]
    assert weight[0][:, -2:].abs().sum() > 0 and not torch.equal(*weight)
    finished = [run / f"cycle{i}" / "phase4.safetensors" for i in (1, 2)]
    assert_rerun_skips(cycles, tmp_path, {"SEEDS": "3 4"}, finished, "2 cycles")
