# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The training objectives on hand-computed cases (paper Eq. 2, Eq. 3, RCF loss, Sec. 3.5)."""

import math

import numpy as np
import pytest
import torch

from edgestereo_ros.evaluation import depth_steps
from edgestereo_ros.model.losses import (
    class_balanced_bce,
    deep_supervision,
    depth_step_weights,
    edge_aware_smoothness,
    masked_l1,
)
from edgestereo_ros.training.data import synthetic_pairs


def test_masked_l1_ignores_invalid_ground_truth():
    pred = torch.tensor([[[[1.0, 2.0, 3.0, 9.0]]]])
    # 0 (KITTI) and inf (Middlebury) are unknown
    gt = torch.tensor([[[[1.0, 0.0, 5.0, float("inf")]]]])
    assert masked_l1(pred, gt).item() == pytest.approx(1.0)  # (|1-1| + |3-5|) / 2


def test_masked_l1_with_no_valid_pixel_is_zero_and_differentiable():
    pred = torch.ones(1, 1, 2, 2, requires_grad=True)
    loss = masked_l1(pred, torch.zeros(1, 1, 2, 2))
    loss.backward()
    assert loss.item() == 0.0 and pred.grad is not None


def test_masked_l1_with_weights_is_the_weighted_mean_of_the_valid_pixels():
    pred = torch.tensor([[[[1.0, 2.0, 3.0, 9.0]]]])
    gt = torch.tensor([[[[2.0, 0.0, 5.0, 9.0]]]])  # errors 1, -, 2, 0
    weight = torch.tensor([[[[3.0, 100.0, 1.0, 1.0]]]])  # the invalid pixel's weight is unused
    assert masked_l1(pred, gt, weight=weight).item() == pytest.approx((3 * 1 + 2) / 5)
    assert masked_l1(pred, gt, weight=torch.ones_like(gt)).item() == pytest.approx(
        masked_l1(pred, gt).item()
    )


def test_depth_step_weights_mark_the_pixels_that_evaluation_calls_near_a_step():
    scenes = synthetic_pairs(5, (96, 160))
    gt = torch.stack([scenes[i]["disparity"] for i in range(3)])
    weights = depth_step_weights(gt, 3.0)
    near = np.stack([depth_steps(g[0].numpy()) for g in gt])
    assert 0.02 < near.mean() < 0.9  # the scenes have steps and flat parts
    np.testing.assert_array_equal(weights[:, 0].numpy() == 3.0, near)
    assert set(np.unique(weights.numpy())) == {1.0, 3.0}


def test_depth_step_weights_reach_a_square_window_around_a_jump():
    gt = torch.full((1, 1, 9, 12), 10.0)
    gt[..., 6:] = 20.0  # a jump between columns 5 and 6: both are step pixels
    gt[0, 0, 0, 0] = 0.0  # unknown: its 10 px "jump" to 0 is no step
    near = depth_step_weights(gt, 2.0, reach=2)[0, 0] == 2.0
    assert near[:, 3:9].all() and not near[:, :3].any() and not near[:, 9:].any()


def test_edge_aware_smoothness_eq2():
    disp = torch.tensor([[[[0.0, 1.0], [0.0, 3.0]]]])
    flat = torch.zeros(1, 1, 2, 2)
    # |dx d| = 1, 3 ; |dy d| = 0, 2 ; N = 4
    assert edge_aware_smoothness(disp, flat).item() == pytest.approx(6 / 4)
    edge = torch.tensor([[[[0.0, 1.0], [0.0, 1.0]]]])  # |dx E| = 1 on both rows, |dy E| = 0
    assert edge_aware_smoothness(disp, edge).item() == pytest.approx((4 * math.exp(-1) + 2) / 4)


def test_class_balanced_cross_entropy_rcf_weights():
    logits = torch.zeros(1, 1, 1, 5)  # p = 0.5 everywhere
    label = torch.tensor([[[[1.0, 0.0, 0.0, 0.0, 0.3]]]])  # last pixel: 0 < y < eta, ignored
    alpha, beta = 1.1 * 3 / 4, 1 / 4  # |Y+| = 1, |Y-| = 3, |Y| = 4
    expected = (alpha * math.log(2) + 3 * beta * math.log(2)) / 5
    assert class_balanced_bce(logits, label).item() == pytest.approx(expected)


def test_class_balanced_cross_entropy_rewards_correct_edges():
    label = torch.tensor([[[[1.0, 0.0, 0.0, 0.0]]]])
    good = torch.tensor([[[[4.0, -4.0, -4.0, -4.0]]]])
    assert class_balanced_bce(good, label) < class_balanced_bce(-good, label)


def test_deep_supervision_sums_scales_at_full_size():
    gt = torch.full((1, 1, 50, 100), 2.0)  # the network pads its input to 64 x 128
    coarse = torch.ones(1, 1, 32, 64)  # 1/2 of the padded grid: u() -> 2 px at full size, no error
    fine = torch.full((1, 1, 64, 128), 3.0)  # full size, 1 px off
    assert deep_supervision([coarse, fine], gt).item() == pytest.approx(1.0)
    smooth = deep_supervision(
        [coarse, fine], gt, edge=torch.zeros(1, 1, 50, 100), smoothness_weight=0.1
    )
    assert smooth.item() == pytest.approx(1.0)  # constant maps are smooth
    half_finest = torch.full((1, 1, 32, 64), 1.5)  # a pyramid that stops at 1/2: 3 px at full size
    assert deep_supervision([coarse, half_finest], gt).item() == pytest.approx(1.0)
