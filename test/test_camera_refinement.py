# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The camera refinement: residual scales at 1/4 and 1/2 of the camera image
(model/camera_refinement.py)."""

import argparse
import csv

import numpy as np
import pytest
import torch
from model_fixtures import HALF, REFINED, tiny_model, train_steps, with_random_outputs

from edgestereo_ros.model import StereoPredictor, count_gflops, load_weights, save_weights
from edgestereo_ros.model.config import preset_config
from edgestereo_ros.model.layers import resize_disparity
from edgestereo_ros.model.losses import depth_step_weights, masked_l1
from edgestereo_ros.stereo.backends import make_predictor
from edgestereo_ros.training import train as train_module
from edgestereo_ros.training.data import synthetic_pairs
from edgestereo_ros.training.forward import forward_at_scale
from edgestereo_ros.training.train import phase_loss, set_trainable

torch.set_num_threads(1)


def scene(height=96, width=160, index=0):
    sample = synthetic_pairs(23, (height, width))[index]

    def to_image(t):
        return (t.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)

    return to_image(sample["left"]), to_image(sample["right"]), sample["disparity"][0].numpy()


def test_an_untrained_refinement_passes_the_network_estimate_through():
    base = with_random_outputs(tiny_model())
    refined = tiny_model(**REFINED)
    # the refinement keeps its zero output convs
    refined.load_state_dict(base.state_dict(), strict=False)
    left, right, _ = scene()
    plain = StereoPredictor(base, inference_scale=0.5).predict(left, right)[0]
    passed = StereoPredictor(refined, inference_scale=0.5).predict(left, right)[0]
    assert np.abs(plain).max() > 1.0
    # bilinear upsampling in two steps instead of one differs at the borders
    inside = np.s_[4:-4, 4:-4]
    assert np.abs(passed - plain)[inside].max() < 0.1 * np.abs(plain).max()
    assert np.median(np.abs(passed - plain)) < 0.02 * np.abs(plain).max()


def test_the_refinement_reads_the_camera_images_and_returns_their_size():
    model = with_random_outputs(tiny_model(**REFINED)).eval()
    left, right, _ = scene()
    cam_l = torch.from_numpy(left).permute(2, 0, 1)[None].float() / 255
    cam_r = torch.from_numpy(right).permute(2, 0, 1)[None].float() / 255
    small_l, small_r = cam_l[..., ::2, ::2], cam_r[..., ::2, ::2]
    with torch.no_grad():
        out = model(small_l, small_r, cam_l, cam_r)
        flipped = model(small_l, small_r, cam_l.flip(-1), cam_r.flip(-1))
    assert out.disparity.shape[-2:] == (96, 160) and out.edge.shape[-2:] == (48, 80)
    # same network input, other camera pixels
    assert (out.disparity - flipped.disparity).abs().max() > 1e-3
    with pytest.raises(ValueError, match="camera images"):
        model(small_l, small_r, cam_l, cam_r[..., :-1])


def test_training_mode_returns_the_two_refinement_estimates():
    model = with_random_outputs(tiny_model(**REFINED)).train()
    left, right = torch.rand(2, 1, 3, 96, 160)
    out = model(left[..., ::2, ::2], right[..., ::2, ::2], left, right)
    assert [tuple(d.shape[-2:]) for d in out.refinements] == [(24, 40), (48, 80)]
    # the network's own 1/4 estimate, on its 64 x 128 padded grid
    assert out.disparities[-1].shape[-2:] == (16, 32)


@pytest.mark.parametrize("steps", [(1, 1), (2, 2)])
def test_traced_backend_matches_eager_with_a_refinement(steps):
    model = with_random_outputs(tiny_model(**REFINED, camera_refinement_steps=steps))
    left, right, _ = scene(80, 144)
    eager = make_predictor("eager", model, inference_scale=0.5).predict(left, right)
    traced = make_predictor("trace", model, inference_scale=0.5).predict(left, right)
    assert eager[0].shape == left.shape[:2]
    np.testing.assert_allclose(traced[0], eager[0], atol=1e-3)
    np.testing.assert_allclose(traced[1], eager[1], atol=1e-5)


def test_refinement_flops_are_counted_at_the_camera_size():
    plain, refined = tiny_model(), tiny_model(**REFINED)
    at_half = count_gflops(refined, 480, 640, (240, 320)) - count_gflops(plain, 240, 320)
    at_full = count_gflops(refined, 960, 1280, (240, 320)) - count_gflops(plain, 240, 320)
    assert at_half > 0 and at_full == pytest.approx(4 * at_half, rel=0.05)


def test_phase_4_trains_the_refinement_and_nothing_else_and_lowers_its_loss():
    torch.manual_seed(0)
    model = with_random_outputs(tiny_model(**REFINED)).train()
    params = set_trainable(model, 4, freeze_backbone=False)
    assert all(
        p.requires_grad == n.startswith("camera_refinement.") for n, p in model.named_parameters()
    )
    frozen = {n: p.detach().clone() for n, p in model.named_parameters() if not p.requires_grad}
    losses = train_steps(model, params, 4, (64, 128), lr=3e-3)
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3
    assert all(torch.equal(p, frozen[n]) for n, p in model.named_parameters() if n in frozen)


def test_phase_5_trains_every_layer_with_the_refinement_in_the_loop():
    torch.manual_seed(0)
    model = with_random_outputs(tiny_model(**REFINED)).train()
    params = set_trainable(model, 5, freeze_backbone=False)
    assert len(params) == len(list(model.parameters()))
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    losses = train_steps(model, params, 5, (128, 256), lr=1e-3, edge_weight=0.5)
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3
    moved = {n.split(".")[0] for n, p in model.named_parameters() if not torch.equal(p, before[n])}
    assert {"backbone", "edge_branch", "residual_pyramid", "camera_refinement"} <= moved


def test_phase_5_supervises_the_network_and_the_refinement_at_the_camera_size():
    model = with_random_outputs(tiny_model(**REFINED)).train()
    data = synthetic_pairs(6, (128, 256))
    batch = {k: data[0][k][None] for k in ("left", "right", "disparity", "edge")}
    out = forward_at_scale(model, batch["left"], batch["right"], model.config.inference_scale)
    expected = train_module.network_loss(out, batch, 0.0, 0.5) + train_module.refinement_loss(
        out, model, batch["disparity"]
    )
    loss, _ = phase_loss(model, model, batch, 5, smoothness_weight=0.0, edge_weight=0.5)
    torch.testing.assert_close(loss, expected)
    # the network at half the crop, to its 1/4
    assert out.disparities[-1].shape[-2:] == (16, 32) and out.edge_logits[0].shape[-2:] == (64, 128)


def test_phase_5_refuses_a_crop_the_shrunk_network_input_would_pad(tmp_path):
    init = save_weights(tiny_model(**REFINED), tmp_path / "init.safetensors")
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    args = parser.parse_args(
        ["--phase", "5", "--init", str(init), "--out", str(tmp_path / "run"), "--crop", "64", "128"]
    )
    with pytest.raises(
        ValueError,
        match="--phase 5 --crop 64 128: the crop shrunk by the scale 0.5",
    ):
        train_module.train_phase(train_module.train_options(args))


def _phase_4_args(tmp_path, *extra, config=REFINED):
    init = save_weights(tiny_model(**config), tmp_path / "init.safetensors")
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    crop = ["--crop", "64", "128", "--batch-size", "1", "--workers", "0", "--eval-every", "0"]
    out = ["--out", str(tmp_path / "run")]
    return parser.parse_args(["--phase", "4", "--init", str(init), *out, *crop, *extra])


def test_camera_scales_take_turns_one_per_iteration(tmp_path, monkeypatch):
    seen = []
    original = train_module.phase_loss

    def recording(*args, **kwargs):
        seen.append(args[-1])
        return original(*args, **kwargs)

    monkeypatch.setattr(train_module, "phase_loss", recording)
    args = _phase_4_args(tmp_path, "--camera-scales", "0.5", "1.0", "--iterations", "3")
    train_module.train_phase(train_module.train_options(args))
    assert seen == [0.5, 1.0, 0.5]


def test_a_camera_phase_at_full_scale_runs_the_network_on_the_crop_itself():
    model = with_random_outputs(tiny_model(**REFINED)).train()
    sample = synthetic_pairs(6, (128, 256))[0]
    batch = {k: sample[k][None] for k in ("left", "right", "disparity", "edge")}
    out = forward_at_scale(model, batch["left"], batch["right"], 1.0)
    assert out.disparities[-1].shape[-2:] == (32, 64)  # the network's 1/4 of the crop
    expected = train_module.refinement_loss(out, model, batch["disparity"])
    loss, _ = phase_loss(model, model, batch, 4, 0.0, scale=1.0)
    torch.testing.assert_close(loss, expected)
    assert not torch.allclose(loss, phase_loss(model, model, batch, 4, 0.0)[0])


def test_step_weight_weighs_the_refinement_loss_beside_the_depth_steps(tmp_path):
    model = with_random_outputs(tiny_model(**REFINED)).train()
    sample = synthetic_pairs(6, (128, 256))[0]
    batch = {k: sample[k][None] for k in ("left", "right", "disparity", "edge")}
    gt = batch["disparity"]
    weighted, _ = phase_loss(model, model, batch, 4, 0.0, step_weight=3.0)
    out = forward_at_scale(model, batch["left"], batch["right"], 0.5)
    weights = depth_step_weights(gt, 3.0)
    upsampled = [resize_disparity(d, gt.shape[-2:]) for d in out.refinements]
    expected = sum(masked_l1(d, gt, None, weights) for d in upsampled)
    torch.testing.assert_close(weighted, expected)
    assert not torch.allclose(weighted, phase_loss(model, model, batch, 4, 0.0)[0])
    args = _phase_4_args(tmp_path, "--step-weight", "3", "--iterations", "2")
    _, meta = load_weights(train_module.train_phase(train_module.train_options(args)))
    assert meta["step_weight"] == "3"  # the weights say how they were trained


@pytest.mark.parametrize("phase, weight", [(3, "3"), (4, "0.5")])
def test_a_step_weight_outside_the_camera_phases_or_below_one_is_refused(tmp_path, phase, weight):
    args = _phase_4_args(tmp_path, "--step-weight", weight, "--phase", str(phase))
    with pytest.raises(ValueError, match=f"--step-weight {weight} with --phase {phase}"):
        train_module.train_phase(train_module.train_options(args))


def test_camera_scales_outside_the_predictors_range_are_refused(tmp_path):
    args = _phase_4_args(tmp_path, "--camera-scales", "0.5", "1.5", "--iterations", "1")
    with pytest.raises(ValueError, match=r"--camera-scales \(0.5, 1.5\): each must lie in"):
        train_module.train_phase(train_module.train_options(args))


def test_camera_scales_where_the_refinement_has_no_work_are_refused(tmp_path):
    # a network to 1/2 of its input: at scale 1.0 its estimate already lies on 1/2 of the camera
    args = _phase_4_args(tmp_path, "--camera-scales", "0.5", "1.0", config=dict(**HALF, **REFINED))
    with pytest.raises(ValueError, match=r"at \[1.0\] the camera refinement has no work"):
        train_module.train_phase(train_module.train_options(args))


def test_phases_1_to_3_leave_the_refinement_frozen():
    model = tiny_model(**REFINED)
    for phase in (1, 2, 3):
        set_trainable(model, phase, freeze_backbone=False)
        assert not any(
            p.requires_grad
            for n, p in model.named_parameters()
            if n.startswith("camera_refinement.")
        )


@pytest.mark.parametrize("phase", [4, 5])
def test_phases_4_and_5_need_a_network_with_a_refinement(phase):
    with pytest.raises(
        ValueError, match=f"--phase {phase} trains the camera refinement.*--warm-start"
    ):
        set_trainable(tiny_model(), phase, freeze_backbone=False)


def test_phase_4_from_the_command_line_writes_weights_and_a_held_out_score(tmp_path):
    init = save_weights(tiny_model(**REFINED), tmp_path / "init.safetensors")
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    args = parser.parse_args(
        [
            "--phase",
            "4",
            "--init",
            str(init),
            "--out",
            str(tmp_path / "run"),
            "--iterations",
            "4",
            "--batch-size",
            "2",
            "--crop",
            "64",
            "128",
            "--workers",
            "0",
            "--eval-every",
            "2",
        ]
    )
    weights = train_module.train_phase(train_module.train_options(args))
    model, meta = load_weights(weights)
    assert meta["phase"] == "4" and model.config.camera_refinement == REFINED["camera_refinement"]
    with open(tmp_path / "run" / "phase4_log.csv") as f:
        held_out = [row["eval_epe"] for row in csv.DictReader(f)]
    assert len(held_out) == 4 and held_out[1] != "" and held_out[0] == ""


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(camera_refinement=(4, 4)), "4 positive widths"),
        (dict(camera_refinement_radii=(4,)), "2 radii"),
    ],
)
def test_bad_refinement_configs_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        preset_config("lite", **bad)


def test_where_the_network_reaches_half_the_camera_the_refinement_is_skipped():
    """A network to 1/2 (stage Q's) at full scale: its estimate already lies
    on 1/2 of the camera."""
    base = with_random_outputs(tiny_model(**HALF))
    refined = with_random_outputs(tiny_model(**HALF, **REFINED))
    refined.load_state_dict(base.state_dict(), strict=False)
    left, right, _ = scene()
    predictor = StereoPredictor(refined, inference_scale=1.0)
    np.testing.assert_array_equal(
        predictor.predict(left, right)[0],
        StereoPredictor(base, inference_scale=1.0).predict(left, right)[0],
    )
    assert predictor.camera_refinement_state == "skipped (inference_scale 1.0)"
    assert count_gflops(refined, 96, 160) == count_gflops(base, 96, 160)
    with pytest.raises(
        ValueError,
        match="no work at this network's inference_scale 1.0: its 1/2 estimate already lies on "
        "1/2 of the camera",
    ):
        set_trainable(tiny_model(inference_scale=1.0, **HALF, **REFINED), 4, freeze_backbone=False)


def test_a_network_to_one_quarter_is_refined_at_every_scale():
    """lite's network stops at 1/4 of its input, so at full scale too the refinement takes it
    to 1/2 of the camera."""
    refined = with_random_outputs(tiny_model(**REFINED))
    left, right, _ = scene()
    predictor = StereoPredictor(refined, inference_scale=1.0)
    assert predictor.camera_refinement_state == "on"
    on = predictor.predict(left, right)[0]
    predictor.refines_on_camera_grid = False
    assert np.abs(on - predictor.predict(left, right)[0]).max() > 1e-3
    assert count_gflops(refined, 96, 160) > count_gflops(tiny_model(), 96, 160)
    set_trainable(tiny_model(inference_scale=1.0, **REFINED), 4, freeze_backbone=False)


def test_the_node_can_switch_the_refinement_off_and_on(make_rig, tmp_path):
    from rclpy.parameter import Parameter

    base = with_random_outputs(tiny_model())
    refined = with_random_outputs(tiny_model(**REFINED), seed=1)
    refined.load_state_dict(base.state_dict(), strict=False)
    weights = save_weights(refined, tmp_path / "refined.safetensors")
    left, right, _ = scene(96, 160)
    rig = make_rig(weights=weights, backend="eager", inference_scale=0.5, camera_refinement=False)
    rig.send_pair(1_000_000_000, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity_image")) >= 1)
    rig.node.set_parameters([Parameter("camera_refinement", value=True)])
    rig.send_pair(2_000_000_000, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity_image")) >= 2)
    maps = [
        np.frombuffer(m.data, np.float32).reshape(m.height, m.width)
        for m in rig.messages("disparity_image")[:2]
    ]
    rig.close()
    np.testing.assert_allclose(
        maps[0], StereoPredictor(base, inference_scale=0.5).predict(left, right)[0], atol=1e-4
    )
    np.testing.assert_allclose(
        maps[1], StereoPredictor(refined, inference_scale=0.5).predict(left, right)[0], atol=1e-4
    )
    assert np.abs(maps[1] - maps[0]).max() > 1e-2


STEPS = dict(**REFINED, camera_refinement_steps=(2, 2))


def test_further_steps_start_at_zero_so_a_grown_network_predicts_as_its_base(tmp_path):
    base = with_random_outputs(tiny_model(**REFINED), seed=4)
    grown = train_module.with_refinement_steps(base, (2, 2))
    assert (
        len(grown.camera_refinement.steps_quarter) == len(grown.camera_refinement.steps_half) == 1
    )
    left, right, _ = scene()
    np.testing.assert_array_equal(
        StereoPredictor(grown, inference_scale=0.5).predict(left, right)[0],
        StereoPredictor(base, inference_scale=0.5).predict(left, right)[0],
    )
    # a file of one step per scale loads unchanged; a grown one keeps its steps
    assert load_weights(save_weights(base, tmp_path / "a.safetensors"))[0].config == base.config
    loaded, _ = load_weights(save_weights(grown, tmp_path / "b.safetensors"))
    assert loaded.config.camera_refinement_steps == (2, 2)
    with pytest.raises(ValueError, match="takes 2 2 steps and can only grow"):
        train_module.with_refinement_steps(grown, (1, 2))


def test_a_further_step_refines_again_around_the_last_estimate():
    one = with_random_outputs(tiny_model(**REFINED), seed=2).camera_refinement
    two = with_random_outputs(tiny_model(**STEPS), seed=2).camera_refinement
    two.load_state_dict(one.state_dict(), strict=False)
    (left, right), edge = torch.rand(2, 1, 3, 96, 160), torch.rand(1, 1, 48, 80)
    disparity = torch.full((1, 1, 12, 20), 2.0)
    with torch.no_grad():
        once, twice = one(left, right, disparity, edge), two(left, right, disparity, edge)
    # the first step's start and cost at 1/4 are shared; the second step moves the estimate
    torch.testing.assert_close(twice.inputs[0], once.inputs[0])
    torch.testing.assert_close(twice.costs[0], once.costs[0])
    assert [tuple(d.shape[-2:]) for d in twice.estimates] == [(24, 40), (48, 80)]
    assert (twice.estimates[0] - once.estimates[0]).abs().max() > 1e-3
    assert (twice.estimates[1] - once.estimates[1]).abs().max() > 1e-3


def test_phase_4_trains_the_further_steps_from_zero():
    torch.manual_seed(1)
    model = train_module.with_refinement_steps(with_random_outputs(tiny_model(**REFINED)), (2, 2))
    params = set_trainable(model.train(), 4, freeze_backbone=False)
    train_steps(model, params, 4, (64, 128), lr=3e-3, steps=5)
    for block in (*model.camera_refinement.steps_quarter, *model.camera_refinement.steps_half):
        assert block.out.weight.abs().sum() > 0


def test_bad_step_counts_are_refused():
    with pytest.raises(ValueError, match="at 1/4, at least 1, and at 1/2, 0 or more"):
        preset_config("lite", camera_refinement_steps=(0, 1))


def test_a_confidence_width_outside_phase_6_is_refused(tmp_path):
    args = _phase_4_args(tmp_path, "--confidence-width", "8")
    with pytest.raises(ValueError, match="--confidence-width with --phase 4"):
        train_module.train_phase(train_module.train_options(args))
