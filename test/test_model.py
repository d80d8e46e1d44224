# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The composed network, presets, weights files and the predictor."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from model_fixtures import FULL_SIZE, HALF, tiny_model
from safetensors.torch import load_file, save_file

from edgestereo_ros.model import (
    PRESETS,
    StereoPredictor,
    WeightsError,
    build_model,
    count_gflops,
    count_parameters,
    load_weights,
    save_weights,
)
from edgestereo_ros.model import predictor as predictor_module
from edgestereo_ros.model.correlation import local_correlation
from edgestereo_ros.model.edgestereo import IMAGE_MEAN, IMAGE_STD
from edgestereo_ros.model.weights import CONFIG_KEY

torch.set_num_threads(1)


@pytest.mark.parametrize("height,width", [(375, 1242), (500, 741), (64, 64), (97, 131)])
def test_odd_sizes_give_input_sized_outputs(height, width):
    model = tiny_model().eval()
    with torch.no_grad():
        out = model(torch.rand(1, 3, height, width), torch.rand(1, 3, height, width))
    assert out.disparity.shape == (1, 1, height, width)
    assert out.edge.shape == (1, 1, height, width)
    assert float(out.disparity.min()) >= 0.0
    assert 0.0 <= float(out.edge.min()) and float(out.edge.max()) <= 1.0
    assert out.disparities is None


@pytest.mark.parametrize("finest", [1, 2, 4])
def test_training_mode_returns_the_refined_scales_coarsest_first(finest):
    model = tiny_model(**{1: FULL_SIZE, 2: HALF, 4: {}}[finest]).train()
    assert model.config.finest_scale == finest
    out = model(torch.rand(2, 3, 100, 150), torch.rand(2, 3, 100, 150))
    sizes = [tuple(d.shape[-2:]) for d in out.disparities]
    # padded to 128 x 192
    assert sizes == [(128 // 2**s, 192 // 2**s) for s in range(6, finest.bit_length() - 2, -1)]
    assert out.disparity.shape[-2:] == (100, 150)
    assert len(out.edge_logits) == 6 and out.cost_prior.shape[-2:] == (32, 48)


@pytest.mark.parametrize("finest", [2, 4])
def test_a_pyramid_that_stops_short_of_full_size_outputs_its_estimate_upsampled(finest):
    torch.manual_seed(0)
    model = tiny_model(**HALF if finest == 2 else {}).train()
    for block in model.residual_pyramid.blocks:
        torch.nn.init.normal_(block.out.weight, std=0.5)
    left, right = torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        out = model(left, right)
    finest_map = out.disparities[-1]
    assert finest_map.shape[-2:] == (64 // finest, 128 // finest) and finest_map.std() > 0.1
    expected = (
        torch.nn.functional.interpolate(
            finest_map, size=(64, 128), mode="bilinear", align_corners=False
        )
        * finest
    )
    torch.testing.assert_close(out.disparity, expected.clamp(min=0.0))
    assert (
        len(model.residual_pyramid.blocks) == 8 - finest.bit_length()
        and len(tiny_model(**FULL_SIZE).residual_pyramid.blocks) == 7
    )


def test_finest_scale_and_decoder_widths_must_agree():
    with pytest.raises(ValueError, match="finest_scale must be 1"):
        build_model("lite", finest_scale=8)
    with pytest.raises(ValueError, match="5 decoder widths"):
        build_model("lite", decoder=(8, 8, 8, 8, 8, 4, 4))
    with pytest.raises(ValueError, match="7 decoder widths"):
        build_model("paper", decoder=(8, 8, 8, 8, 8, 4))


def test_cp_rpn_has_no_edge_branch():
    model = tiny_model(edge=False).eval()
    assert model.edge_branch is None
    with torch.no_grad():
        out = model(torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128))
    assert out.edge is None and out.disparity.shape == (1, 1, 64, 128)
    assert count_parameters(model) < count_parameters(tiny_model())


def test_default_build_is_the_lite_edgestereo():
    model = build_model()
    assert model.config.preset == "lite" and model.edge_branch is not None
    assert model.context_pyramid.spec == "P-2_4_8_16"
    assert model.config.max_displacement == 40


def test_lite_costs_at_most_6_gflop_at_its_default_inference_size():
    model = build_model("lite")
    predictor = StereoPredictor(model)
    h, w = predictor.inference_size(480, 640)
    # the network at h x w, its camera refinement at 640 x 480
    gflop = count_gflops(model, 480, 640, (h, w))
    assert gflop <= 6.0, f"lite at {h}x{w}: {gflop:.2f} GFLOP"
    assert count_gflops(build_model("paper"), 480, 640) > 20 * gflop  # same topology, VGG-16 widths


def test_presets_share_topology_up_to_the_one_quarter_block():
    lite, paper = build_model("lite"), build_model("paper")
    # 1/2 and full size: lite stops at 1/4
    finer_blocks = ("residual_pyramid.blocks.5", "residual_pyramid.blocks.6")
    assert [
        n
        for n, _ in lite.named_modules()
        if n != "prior_logits" and not n.startswith("camera_refinement")
    ] == [n for n, _ in paper.named_modules() if not n.startswith(finer_blocks)]
    assert set(PRESETS) == {"lite", "paper", "quarter"}


def test_model_imports_without_rclpy():
    code = (
        "import sys\nfor name in ('rclpy', 'sensor_msgs', 'stereo_msgs', 'diagnostic_msgs'):\n    "
        "sys.modules[name] = None  # importing any of them now fails\nimport edgestereo_ros.model "
        "as m\nm.build_model('lite')\nassert not any(k.startswith(('rclpy', 'sensor_msgs')) and "
        "sys.modules[k] for k in sys.modules)\nprint('ok')\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_weights_round_trip(tmp_path):
    model = tiny_model(context_pyramid="D-12_9_6_3")
    path = save_weights(model, tmp_path / "w.safetensors", metadata={"note": "test"})
    loaded, meta = load_weights(path)
    assert loaded.config == model.config and meta["note"] == "test"
    for key, value in model.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[key], value)


def test_corrupt_weights_file_names_the_file(tmp_path):
    path = tmp_path / "broken.safetensors"
    path.write_bytes(b"\x00\x01 definitely not safetensors")
    with pytest.raises(WeightsError, match="broken.safetensors"):
        StereoPredictor.from_pretrained(path)


def test_missing_weights_file_names_the_file(tmp_path):
    with pytest.raises(WeightsError, match="nowhere.safetensors.*does not exist"):
        load_weights(tmp_path / "nowhere.safetensors")


def test_mismatched_weights_say_what_differs(tmp_path):
    from safetensors.torch import load_file, save_file

    path = save_weights(tiny_model(), tmp_path / "w.safetensors")
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as handle:
        meta = handle.metadata()
    tensors = load_file(str(path))
    tensors["reduce.0.weight"] = torch.zeros(3, 3, 3, 3)
    del tensors["mix.0.bias"]
    save_file(tensors, str(path), metadata=meta)
    with pytest.raises(WeightsError) as info:
        load_weights(path)
    message = str(info.value)
    assert "w.safetensors" in message and "mix.0.bias" in message and "reduce.0.weight" in message


def test_weights_without_config_are_refused(tmp_path):
    from safetensors.torch import save_file

    path = tmp_path / "plain.safetensors"
    save_file({"x": torch.zeros(1)}, str(path))
    with pytest.raises(WeightsError, match="plain.safetensors.*edgestereo_config"):
        load_weights(path)


def test_from_pretrained_without_installed_weights_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(predictor_module, "DEFAULT_WEIGHTS", tmp_path / "absent.safetensors")
    with pytest.raises(WeightsError, match="no default weights are installed"):
        StereoPredictor.from_pretrained()


def test_predictor_numpy_in_numpy_out(tmp_path):
    path = save_weights(tiny_model(), tmp_path / "w.safetensors")
    predictor = StereoPredictor.from_pretrained(path, num_threads=1, inference_scale=0.5)
    assert predictor.inference_size(375, 1242) == (188, 621)
    rgb = np.random.default_rng(0).integers(0, 255, (75, 123, 3), dtype=np.uint8)
    disp, edge = predictor.predict(rgb, rgb)
    assert disp.shape == (75, 123) and disp.dtype == np.float32
    assert edge.shape == (75, 123) and edge.dtype == np.float32
    mono, _ = predictor.predict(rgb[..., 0], rgb[..., 0])
    assert mono.shape == (75, 123)
    with pytest.raises(ValueError, match="differ in size"):
        predictor.predict(rgb, rgb[:-1])
    with pytest.raises(ValueError, match="inference_scale"):
        StereoPredictor.from_pretrained(path, inference_scale=1.5)


def test_lite_uses_leaky_relu_and_paper_plain_relu():
    def activations(model):
        return {
            type(m) for m in model.modules() if isinstance(m, (torch.nn.ReLU, torch.nn.LeakyReLU))
        }

    lite = build_model("lite")
    assert activations(lite) == {torch.nn.LeakyReLU}
    assert all(m.negative_slope == 0.1 for m in lite.modules() if isinstance(m, torch.nn.LeakyReLU))
    assert activations(build_model("paper")) == {torch.nn.ReLU}
    with pytest.raises(ValueError, match="leaky_relu_slope"):
        build_model("lite", leaky_relu_slope=1.5)


def test_a_weights_file_keeps_its_activation(tmp_path):
    relu = tiny_model(leaky_relu_slope=0.0)
    model, _ = load_weights(save_weights(relu, tmp_path / "relu.safetensors"))
    assert model.config.leaky_relu_slope == 0.0
    assert not any(isinstance(m, torch.nn.LeakyReLU) for m in model.modules())


def test_lite_reads_a_local_cost_at_one_eighth_and_one_quarter_and_paper_does_not():
    def block_inputs(model):
        return [block.body[0][0].in_channels for block in model.residual_pyramid.blocks]

    without = block_inputs(tiny_model(local_cost_radius=0))
    with_cost = block_inputs(tiny_model())
    assert [a - b for a, b in zip(with_cost, without)] == [0, 0, 0, 9, 9]  # 2r + 1 shifts, r = 4
    without = block_inputs(tiny_model(local_cost_radius=0, **HALF))
    # stage Q's, with the 1/2 cost
    assert [a - b for a, b in zip(block_inputs(tiny_model(**HALF)), without)] == [0, 0, 0, 9, 9, 9]
    without = block_inputs(tiny_model(local_cost_radius=0, **FULL_SIZE))
    # files written before the 1/2 cost
    older = block_inputs(tiny_model(local_cost_scales=(8, 4), **FULL_SIZE))
    assert [a - b for a, b in zip(older, without)] == [0, 0, 0, 9, 9, 0, 0]
    assert build_model("paper").config.local_cost_radius == 0
    with pytest.raises(ValueError, match="local_cost_radius"):
        build_model("lite", local_cost_radius=41)
    for scales in ((16,), (4, 4), (1,)):
        with pytest.raises(ValueError, match="local_cost_scales"):
            build_model("lite", local_cost_scales=scales)
    with pytest.raises(
        ValueError,
        match=r"local_cost_scales \(8, 4, 2\) reach below the pyramid's finest scale, 1/4",
    ):
        build_model("lite", local_cost_scales=(8, 4, 2))


def test_the_half_scale_cost_is_the_local_correlation_of_conv2_2_around_the_estimate():
    torch.manual_seed(0)
    model = tiny_model(**{**HALF, "local_cost_scales": (2,)}).eval()
    for block in model.residual_pyramid.blocks:  # non-zero residuals, so the estimate is not flat
        torch.nn.init.normal_(block.out.weight, std=0.5)
    seen = {}
    model.residual_pyramid.blocks[5].body[0].register_forward_hook(
        lambda module, args, output: seen.update(x=args[0])
    )
    left, right = torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        model(left, right)
        mean, std = (
            torch.tensor(IMAGE_MEAN).view(1, 3, 1, 1),
            torch.tensor(IMAGE_STD).view(1, 3, 1, 1),
        )
        conv2_2 = model.backbone(torch.cat(((left - mean) / std, (right - mean) / std))).conv2_2
    unit = torch.nn.functional.normalize(conv2_2, dim=1) * conv2_2.shape[1] ** 0.5
    disp_up = seen["x"][:, -16:-15]  # u(d_{s+1}), then warped I_R (3), error (3), the cost (9)
    assert disp_up.std() > 0.1
    torch.testing.assert_close(seen["x"][:, -9:], local_correlation(unit[:1], unit[1:], disp_up, 4))


def test_a_weights_file_from_before_the_half_scale_cost_and_finest_scale_loads_as_it_was_trained(
    tmp_path,
):
    older = tiny_model(local_cost_scales=(8, 4), **FULL_SIZE)
    path = save_weights(older, tmp_path / "older.safetensors")
    config = older.config.to_dict()
    # the fields did not exist when such files were written
    del config["local_cost_scales"], config["finest_scale"]
    save_file(load_file(str(path)), str(path), metadata={CONFIG_KEY: json.dumps(config)})
    model, _ = load_weights(path)
    assert model.config.local_cost_scales == (8, 4) and model.config.finest_scale == 1
    left, right = torch.rand(1, 3, 64, 128), torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        torch.testing.assert_close(
            model.eval()(left, right).disparity, older.eval()(left, right).disparity
        )
