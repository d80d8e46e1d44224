# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The ``quarter`` preset: a strided stem, HED_beta on three stages, a pyramid from 1/32 to 1/2
without the warps, and convex upsampling to the input grid (model/backbone.py,
model/residual_pyramid.py)."""

import numpy as np
import pytest
import torch
from model_fixtures import motorcycle_quarter, train_steps, with_random_outputs

from edgestereo_ros.model import StereoPredictor, build_model, preset_config
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.tools.cli import main
from edgestereo_ros.training.checkpoint import load_checkpoint
from edgestereo_ros.training.train import (
    TrainOptions,
    load_vgg16_backbone,
    set_trainable,
    train_phase,
)

torch.set_num_threads(1)

TINY_QUARTER = dict(
    backbone=(4, 4, 4, 4, 4),
    reduced_width=4,
    mixed_width=8,
    context_width=2,
    encoder=(8, 8, 8, 8),
    decoder=(8, 8, 8, 8, 4),
    convex_upsampling=4,
)


def tiny_quarter(**overrides):
    return build_model("quarter", **{**TINY_QUARTER, **overrides})


def test_the_preset_runs_on_the_camera_grid_and_matches_on_a_quarter_of_it():
    config = preset_config("quarter")
    assert config.inference_scale == 1.0 and config.backbone_stem == "strided"
    assert config.refined_scales == 5 and not config.camera_refinement
    model = build_model("quarter").eval()
    image = torch.rand(1, 3, 96, 128)
    features = model.backbone(image)
    sizes = [tuple(f.shape[-2:]) for f in features]
    assert sizes == [(48, 64), (24, 32), (24, 32)]
    assert model.backbone.half_scale(features) is features.conv1_2
    assert model.edge_branch.conv4 is None and model.edge_branch.conv5 is None
    assert model.edge_branch.fuse.in_channels == 3
    assert not any(name.startswith("edge_branch.conv4") for name in model.state_dict())


def test_a_camera_image_needs_no_padding_and_any_size_comes_back_whole():
    model = with_random_outputs(tiny_quarter(), seed=3)
    left, right = torch.rand(2, 1, 3, 96, 160)
    with torch.no_grad():
        out = model.train()(left, right)
    assert out.padding_multiple == 32  # 96 x 160: no padding
    grids = [tuple(d.shape[-2:]) for d in out.disparities]
    assert grids == [(3, 5), (6, 10), (12, 20), (24, 40), (48, 80), (96, 160)]
    assert [tuple(e.shape[-2:]) for e in out.edge_logits] == [(48, 80)] * 4
    odd = torch.rand(2, 1, 3, 70, 90)
    with torch.no_grad():
        served = model.eval()(*odd)
    assert served.disparity.shape == (1, 1, 70, 90) and served.edge.shape == (1, 1, 70, 90)
    assert served.disparity.min() >= 0 and 0 <= served.edge.min() <= served.edge.max() <= 1


def test_the_convex_map_is_the_output_and_trains_with_the_pyramid():
    model = with_random_outputs(tiny_quarter(), seed=1).train()
    left, right = torch.rand(2, 1, 3, 64, 96)
    out = model(left, right)
    torch.testing.assert_close(out.disparity, out.disparities[-1].clamp(min=0.0))
    for phase in (2, 3):
        params = set_trainable(model, phase, freeze_backbone=False)
        assert any(p is model.convex_upsampling.hidden.weight for p in params)
    params = set_trainable(model, 3, freeze_backbone=False)
    before = model.convex_upsampling.hidden.weight.detach().clone()
    losses = train_steps(model, params, 3, (64, 96), lr=1e-3, steps=3, edge_weight=0.5)
    assert np.isfinite(losses).all()
    assert not model.convex_upsampling.hidden.weight.detach().equal(before)


def test_without_geometry_the_blocks_see_no_warps():
    with_warps = tiny_quarter(geometry=True)
    without = tiny_quarter()
    widths = [block.body[0][0].in_channels for block in without.residual_pyramid.blocks]
    warped = [block.body[0][0].in_channels for block in with_warps.residual_pyramid.blocks]
    # u(d) is kept; the two views, the warped view and its error (12 channels) are not
    assert [w - v for w, v in zip(warped, widths)] == [0, 12, 12, 12, 12]
    left, right = torch.rand(2, 1, 3, 64, 96)
    with torch.no_grad():
        assert with_warps.eval()(left, right).disparity.shape == (1, 1, 64, 96)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            dict(finest_scale=1, decoder=(8,) * 6, convex_upsampling=0),
            "strided backbone_stem has no full-size",
        ),
        (dict(encoder=(8,) * 5), r"4 encoder widths \(1/4..1/32\)"),
        (dict(coarsest_scale=16), "coarsest_scale must be 32 or 64"),
        (dict(edge_stages=4), "edge_stages must be 3 or 5"),
        (dict(decoder_depth=0), "decoder_depth must be >= 1"),
        (dict(backbone_stem="resnet"), "backbone_stem must be 'vgg' or 'strided'"),
        (dict(finest_scale=4, decoder=(8,) * 4), "the pyramid's \\(finest_scale 2, got 4\\)"),
    ],
)
def test_settings_the_network_cannot_build_are_refused(overrides, message):
    with pytest.raises(ValueError, match=message):
        preset_config("quarter", **overrides)


def test_vgg_weights_are_refused_for_the_strided_stem(tmp_path):
    with pytest.raises(ValueError, match="backbone_stem 'strided'") as error:
        load_vgg16_backbone(tiny_quarter(), tmp_path / "vgg16.pth")
    assert "vgg16.pth" in str(error.value)


def test_the_traced_predictor_serves_what_the_eager_one_does():
    left, right = motorcycle_quarter()
    model = with_random_outputs(tiny_quarter(), seed=2).eval()
    eager = StereoPredictor(model).predict(left, right)
    traced = make_predictor("trace", model).predict(left, right)
    assert eager[0].shape == left.shape[:2]
    np.testing.assert_allclose(traced[0], eager[0], atol=1e-3)
    np.testing.assert_allclose(traced[1], eager[1], atol=1e-4)


def test_a_phase_stopped_by_minutes_resumes_to_its_end(tmp_path):
    options = dict(
        phase=2,
        out=tmp_path / "run",
        preset="quarter",
        iterations=10_000,
        batch_size=1,
        crop=(64, 64),
        workers=0,
        eval_every=0,
        minutes=0.02,
    )
    partial = train_phase(TrainOptions(**options))
    assert partial == tmp_path / "run" / "phase2_partial.safetensors" and partial.is_file()
    assert not (tmp_path / "run" / "phase2.safetensors").exists()
    stopped = load_checkpoint(tmp_path / "run" / "phase2_last.pt")["step"]
    assert 1 <= stopped < 10_000
    done = train_phase(
        TrainOptions(**{**options, "iterations": stopped + 2, "minutes": None, "resume": True})
    )
    assert done == tmp_path / "run" / "phase2.safetensors" and not partial.exists()
    assert load_checkpoint(tmp_path / "run" / "phase2_last.pt")["step"] == stopped + 2


def test_phases_without_a_recipe_are_refused_by_the_cli(tmp_path):
    with pytest.raises(ValueError, match="--preset quarter: its phases are 1, 2, 3"):
        main(["train", "--phase", "4", "--preset", "quarter", "--out", str(tmp_path)])
