# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Disparity metrics on hand-made cases with known answers, and the occlusion mask against the
synthetic renderer's."""

import numpy as np
import pytest

from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.evaluation.metrics import (
    ErrorCounts,
    depth_steps,
    disparity_metrics,
    error_counts,
    right_occlusion,
    valid_mask,
)


def test_hand_made_errors():
    gt = np.array([[10.0, 10.0, 10.0, 10.0, 100.0, 0.0, np.inf, np.nan]], np.float32)
    pred = np.array([[10.0, 11.5, 12.5, 14.0, 104.0, 50.0, 50.0, 50.0]], np.float32)
    # valid: the first five; errors 0, 1.5, 2.5, 4, 4
    m = disparity_metrics(pred, gt)
    assert m.valid_pixels == 5
    assert m.epe == pytest.approx(12.0 / 5)
    assert m.bad1 == pytest.approx(80.0)  # 1.5, 2.5, 4, 4 > 1
    assert m.bad2 == pytest.approx(60.0)
    assert m.bad3 == pytest.approx(40.0)
    assert m.d1 == pytest.approx(20.0)  # 4 px > 5 % of 10, but not of 100


def test_thresholds_are_strict():
    gt = np.full((1, 3), 20.0)
    m = disparity_metrics(gt + np.array([[1.0, 2.0, 3.0]]), gt)
    assert (m.bad1, m.bad2, m.bad3, m.d1) == pytest.approx((200 / 3, 100 / 3, 0.0, 0.0))


def test_d1_needs_both_conditions():
    gt = np.array([[40.0, 100.0, 100.0]])
    # 2.5 px > 5 % of 40 but <= 3 px; 4 px <= 5 % of 100; 6 px both
    pred = gt + np.array([[2.5, 4.0, 6.0]])
    assert disparity_metrics(pred, gt).d1 == pytest.approx(100 / 3)


def test_pooling_weights_pixels_not_pairs():
    a = error_counts(np.array([[1.0]]), np.array([[5.0]]))  # 1 pixel, error 4
    b = error_counts(np.full((1, 3), 5.0), np.full((1, 3), 5.0))  # 3 pixels, error 0
    pooled = (ErrorCounts() + a + b).summary()
    assert (
        pooled.valid_pixels == 4
        and pooled.epe == pytest.approx(1.0)
        and pooled.bad3 == pytest.approx(25.0)
    )


def test_no_valid_pixels_gives_nan():
    m = disparity_metrics(np.ones((2, 2)), np.zeros((2, 2)))
    assert m.valid_pixels == 0 and np.isnan(m.epe)


def test_valid_mask():
    np.testing.assert_array_equal(
        valid_mask(np.array([0.0, -1.0, np.inf, np.nan, 0.5])), [False, False, False, False, True]
    )


def test_errors():
    with pytest.raises(ValueError, match="one H x W shape"):
        disparity_metrics(np.ones((2, 3)), np.ones((3, 2)))
    with pytest.raises(ValueError, match="not dense: 1 non-finite"):
        disparity_metrics(np.array([[np.nan, 1.0, np.nan]]), np.array([[1.0, 1.0, 0.0]]))


def test_depth_steps_mark_the_pixels_within_reach_of_a_jump():
    gt = np.full((9, 12), 20.0, np.float32)
    gt[:, 6:] = 30.0  # a 10 px step between columns 5 and 6
    gt[:, 9:] += np.arange(3, dtype=np.float32)  # a slant of 1 px a column: no step
    near = depth_steps(gt, jump=2.0, reach=2)
    assert near[:, 3:9].all()  # columns 5 and 6 and 2 px either side
    assert not near[:, :3].any() and not near[:, 9:].any()


def test_depth_steps_ignore_jumps_to_pixels_without_ground_truth():
    gt = np.full((5, 8), 40.0, np.float32)
    gt[:, 4] = np.nan  # an occlusion hole: no step beside it
    gt[0, 0] = 0.0
    assert not depth_steps(gt, jump=2.0, reach=1).any()
    with pytest.raises(ValueError, match="jump"):
        depth_steps(gt, jump=0.0)


def test_right_occlusion_is_the_band_a_nearer_step_hides_and_the_left_border():
    gt = np.full((4, 30), 5.0, np.float32)
    gt[:, 15:] = 9.0  # nearer on the right: it hides the 4 px of background left of it
    hidden = right_occlusion(gt)
    assert hidden[:, :5].all()  # x - 5 < 0: outside the right view
    assert hidden[:, 11:15].all() and not hidden[:, 5:11].any() and not hidden[:, 15:].any()


def test_right_occlusion_agrees_with_the_renderers_occlusion():
    """On synthetic scenes, whose renderer composites both views and records what the right
    view does not see, the ground truth alone finds the same pixels."""
    for index in range(6):
        scene = render_scene(5, index, SceneSettings())
        valid = valid_mask(scene["disparity"])
        truth = scene["occlusion"] > 0.5
        found = right_occlusion(scene["disparity"])
        assert truth[valid].mean() > 0.04  # every scene has occlusions to find
        assert (found == truth)[valid].mean() > 0.98
