# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""StereoSGBM baseline: Middlebury-style hole filling and recovery of a known shift."""

import numpy as np
import pytest

from edgestereo_ros.evaluation.sgbm import SGBM, fill_holes, num_disparities_for, sgbm_disparity


def test_fill_holes_takes_the_smaller_neighbour():
    nan = np.nan
    row = np.array([[nan, 5.0, nan, nan, 2.0, 0.0, 7.0, nan]], np.float32)
    # left edge: only a right neighbour (5); between 5 and 2: 2; between 2 and 7: 2; right edge: 7
    np.testing.assert_array_equal(fill_holes(row), [[5.0, 5.0, 2.0, 2.0, 2.0, 2.0, 7.0, 7.0]])


def test_fill_holes_rows_are_independent_and_mask_is_explicit():
    disp = np.array([[1.0, 9.0, 3.0], [4.0, 4.0, 4.0], [0.0, 0.0, 0.0]], np.float32)
    valid = np.array([[True, False, True], [True, True, True], [False, False, False]])
    np.testing.assert_array_equal(
        fill_holes(disp, valid, fallback=-1.0),
        [[1.0, 1.0, 3.0], [4.0, 4.0, 4.0], [-1.0, -1.0, -1.0]],
    )


def test_num_disparities_for():
    assert [num_disparities_for(d) for d in (0.0, 15.0, 15.99, 16.0, 59.9, 64.0)] == [
        16,
        16,
        16,
        32,
        64,
        80,
    ]


def test_sgbm_recovers_a_shift():
    rng = np.random.default_rng(0)
    shift = 9
    texture = rng.integers(0, 256, (48, 112, 3), dtype=np.uint8)
    # right pixel x - d shows left pixel x
    left, right = texture[:, :96], texture[:, shift : shift + 96]
    disp = sgbm_disparity(left, right, num_disparities=16)
    assert disp.shape == (48, 96) and np.isfinite(disp).all()
    assert np.median(disp) == pytest.approx(shift, abs=0.1)
    assert np.mean(np.abs(disp[:, 16:] - shift) < 0.5) > 0.95


def test_sgbm_without_filling_marks_holes_nan():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (32, 64), dtype=np.uint8)
    disp = SGBM(16, fill=False)(img, img)
    assert np.isnan(disp[:, :8]).all()  # the left border cannot be matched


def test_sgbm_errors():
    with pytest.raises(ValueError, match="multiple of 16"):
        SGBM(num_disparities=40)
    with pytest.raises(ValueError, match="odd"):
        SGBM(block_size=4)
    with pytest.raises(ValueError, match="two uint8 images of one shape"):
        SGBM()(np.zeros((8, 8), np.float32), np.zeros((8, 8), np.float32))
