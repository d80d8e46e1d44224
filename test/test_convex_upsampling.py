# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Image-guided convex upsampling of d_2 to the camera grid, and training phase 7
(model/convex_upsampling.py)."""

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

from edgestereo_ros.model import StereoPredictor, load_weights, save_weights
from edgestereo_ros.model.camera_refinement import GREY_MEAN, GREY_STD
from edgestereo_ros.model.convex_upsampling import ConvexUpsampling
from edgestereo_ros.model.layers import resize_disparity
from edgestereo_ros.model.losses import masked_l1, valid_mask
from edgestereo_ros.model.traced import TracedEdgeStereo
from edgestereo_ros.training.data import synthetic_pairs
from edgestereo_ros.training.forward import forward_at_scale
from edgestereo_ros.training.train import (
    phase_loss,
    set_trainable,
    with_convex_upsampling,
)

torch.set_num_threads(1)
CONVEX = dict(REFINED, convex_upsampling=4)


@pytest.fixture(scope="module")
def pair():
    return motorcycle_quarter(even_sides=True)


def step_scene(size=(24, 32), edge_column=13):
    """A camera view with a bright foreground left of ``edge_column`` (odd: inside a 1/2 cell)
    at disparity 20 before a background at 4, and that disparity's 1/2-grid version
    (each cell the mean of its two columns: the cell on the edge is blended)."""
    h, w = size
    gt = torch.full((1, 1, h, w), 4.0)
    gt[..., :edge_column] = 20.0
    image = torch.full((1, 3, h, w), 0.2)
    image[..., :edge_column] = 0.8
    half = torch.nn.functional.avg_pool2d(gt, 2) / 2.0
    return image, gt, half


def test_a_new_module_upsamples_as_bilinear_does():
    torch.manual_seed(0)
    disparity = torch.rand(2, 1, 12, 16) * 30.0
    module = ConvexUpsampling(8)
    module.start_as_bilinear()
    camera = torch.rand(2, 3, 24, 32)
    ours = module(disparity, camera, torch.rand(2, 1, 12, 16))
    bilinear = resize_disparity(disparity, (24, 32))
    assert ours.shape == bilinear.shape
    assert (ours - bilinear).abs().max() < 1e-4


def test_each_pixel_lies_between_the_cells_bilinear_reads_and_odd_sizes_are_cut():
    torch.manual_seed(1)
    module = ConvexUpsampling(8)
    with torch.no_grad():
        module.logits.weight.normal_(0.0, 1.0)
    disparity = torch.rand(1, 1, 12, 16) * 30.0
    out = module(disparity, torch.rand(1, 3, 23, 31), None)
    assert out.shape[-2:] == (23, 31)
    # each camera pixel's bounds: the 2x2 cells bilinear interpolation reads for it
    padded = torch.nn.functional.pad(2.0 * disparity, (1, 1, 1, 1), mode="replicate")
    cells = torch.nn.functional.unfold(padded, 2).view(1, 4, 13, 17)
    low, high = (
        torch.nn.functional.interpolate(bound, scale_factor=2)[..., 1:, 1:]
        for bound in (cells.amin(1, keepdim=True), cells.amax(1, keepdim=True))
    )
    assert (out >= low[..., :23, :31] - 1e-4).all() and (out <= high[..., :23, :31] + 1e-4).all()


def test_it_learns_to_take_one_side_of_an_edge_inside_a_cell():
    torch.manual_seed(2)
    image, gt, half = step_scene()
    module = ConvexUpsampling(8)
    module.start_as_bilinear()
    optimizer = torch.optim.Adam(module.parameters(), lr=1e-2)
    for _ in range(150):
        loss = (module(half, image, None) - gt).abs().mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    bilinear = (resize_disparity(half, gt.shape[-2:]) - gt).abs()
    learned = (module(half, image, None) - gt).abs()
    assert learned.mean() < 0.5 * bilinear.mean()
    # the blended cell's two columns now take their own sides
    assert learned[..., 12:14].max() < 2.0 < bilinear[..., 12:14].max()


def test_the_network_with_it_predicts_at_the_camera_size_and_traces(pair):
    model = with_random_outputs(tiny_model(**CONVEX)).eval()
    with torch.no_grad():
        model.convex_upsampling.logits.weight.normal_(0.0, 0.5)
    eager = StereoPredictor(model, inference_scale=0.5).predict(*pair)[0]
    assert eager.shape == pair[0].shape[:2]
    traced = StereoPredictor(TracedEdgeStereo(model), inference_scale=0.5).predict(*pair)[0]
    assert np.abs(traced - eager).max() < 1e-4
    plain = with_random_outputs(tiny_model(**REFINED)).eval()
    plain.load_state_dict(model.state_dict(), strict=False)
    bilinear = StereoPredictor(plain, inference_scale=0.5).predict(*pair)[0]
    assert np.abs(bilinear - eager).mean() > 1e-3


def test_phase_7_trains_it_alone_and_lowers_its_loss():
    torch.manual_seed(0)
    model = with_convex_upsampling(with_random_outputs(tiny_model(**REFINED)), width=4).train()
    params = set_trainable(model, 7, freeze_backbone=False)
    assert params and all(
        p.requires_grad == n.startswith("convex_upsampling.") for n, p in model.named_parameters()
    )
    frozen = {n: p.detach().clone() for n, p in model.named_parameters() if not p.requires_grad}
    losses = train_steps(model, params, 7, (64, 128), lr=3e-3)
    assert sum(losses[-3:]) / 3 < sum(losses[:3]) / 3
    assert all(torch.equal(p, frozen[n]) for n, p in model.named_parameters() if n in frozen)


def test_phases_4_and_5_train_it_and_phases_2_3_and_6_do_not():
    model = tiny_model(**CONVEX, confidence_head=4)
    trains = {}
    for phase in (2, 3, 4, 5, 6):
        set_trainable(model, phase, freeze_backbone=False)
        trains[phase] = any(
            p.requires_grad for n, p in model.named_parameters() if n.startswith("convex_")
        )
    assert trains == {2: False, 3: False, 4: True, 5: True, 6: False}


def test_phases_4_and_5_supervise_its_output_so_phase_5_trains_it():
    torch.manual_seed(5)
    model = with_random_outputs(tiny_model(**CONVEX)).train()
    with torch.no_grad():
        model.convex_upsampling.logits.weight.normal_(0.0, 0.5)
    data = synthetic_pairs(6, (128, 256))
    batch = {k: data[0][k][None] for k in ("left", "right", "disparity", "edge")}
    set_trainable(model, 5, freeze_backbone=False)
    loss, _ = phase_loss(model, model, batch, 5, smoothness_weight=0.0)
    loss.backward()
    grads = [p.grad for n, p in model.named_parameters() if n.startswith("convex_upsampling.")]
    assert grads and all(g is not None and g.abs().sum() > 0 for g in grads)
    # phase 4: the refinement's last term is the module's output, not the bilinear one
    out = forward_at_scale(model, batch["left"], batch["right"], model.config.inference_scale)
    gt = batch["disparity"]
    expected = masked_l1(resize_disparity(out.refinements[0], gt.shape[-2:]), gt, valid_mask(gt))
    expected = expected + masked_l1(out.disparity, gt, valid_mask(gt))
    torch.testing.assert_close(phase_loss(model, model, batch, 4, 0.0)[0], expected)


def test_it_travels_in_the_weights_file_and_a_file_without_it_still_loads(tmp_path, pair):
    model = with_random_outputs(tiny_model(**CONVEX), seed=3).eval()
    path = save_weights(model, tmp_path / "convex.safetensors")
    loaded, _ = load_weights(path)
    assert loaded.config.convex_upsampling == 4
    ours = StereoPredictor(loaded.eval(), inference_scale=0.5).predict(*pair)[0]
    assert np.array_equal(ours, StereoPredictor(model, inference_scale=0.5).predict(*pair)[0])
    plain = save_weights(tiny_model(**REFINED), tmp_path / "plain.safetensors")
    assert load_weights(plain)[0].convex_upsampling is None


def test_it_needs_the_camera_refinement():
    with pytest.raises(ValueError, match="convex_upsampling.*camera refinement"):
        tiny_model(convex_upsampling=4)


def test_train_phase_7_gives_a_network_without_it_one_that_starts_as_bilinear(tmp_path, pair):
    base, weights = train_tiny_phase(tmp_path, 7, iterations=1, lr=1e-12)
    grown = StereoPredictor.from_pretrained(weights, backend="eager")
    assert grown.model.config.convex_upsampling > 0
    plain = StereoPredictor.from_pretrained(base, backend="eager")
    # one step at a vanishing rate: the new module still reproduces the bilinear upsampling
    ours, theirs = grown.predict(*pair)[0], plain.predict(*pair)[0]
    assert np.abs(ours - theirs).mean() < 0.01 * max(float(theirs.mean()), 1.0)
    assert (tmp_path / "run" / "phase7_log.csv").read_text().count("\n") == 2


def test_its_pixel_kernel_is_the_3x3_convolution_over_the_cells_pixels():
    torch.manual_seed(4)
    module = ConvexUpsampling(8)
    left = torch.rand(1, 3, 23, 33)  # odd sides: the view is padded to whole cells
    ours = module._from_pixels(left, (12, 17))
    view = (torch.nn.functional.pad(left, (0, 1, 0, 1), mode="replicate") - GREY_MEAN) / GREY_STD
    pixels = torch.nn.functional.pixel_unshuffle(view, 2)
    weight = module.hidden.weight[:, : pixels.shape[1]]
    theirs = torch.nn.functional.conv2d(pixels, weight, module.hidden.bias, padding=1)
    assert ours.shape == theirs.shape == (1, 8, 12, 17)
    assert (ours - theirs).abs().max() < 1e-5
