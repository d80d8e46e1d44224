# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The block bootstrap that says whether a difference on Motorcycle is more than its regions."""

import numpy as np
import pytest

from edgestereo_ros.data.loaders import motorcycle
from edgestereo_ros.evaluation.metrics import disparity_metrics
from edgestereo_ros.evaluation.noise import block_bootstrap


@pytest.fixture(scope="module")
def truth():
    gt = np.asarray(motorcycle()["disparity"], np.float64)
    return gt, np.where(np.isfinite(gt) & (gt > 0), gt, 0.0)


def test_a_gain_everywhere_is_clear_and_exact(truth):
    gt, dense = truth
    rng = np.random.default_rng(1)
    base = dense + rng.normal(0.0, 2.0, gt.shape)
    better = dense + rng.normal(0.0, 1.0, gt.shape)
    epe, bad3 = block_bootstrap(base, better, gt)
    expected = disparity_metrics(better, gt).epe - disparity_metrics(base, gt).epe
    assert epe.delta == pytest.approx(expected)
    assert epe.low <= epe.delta <= epe.high < 0 and epe.clear()
    assert bad3.high < 0 and bad3.clear()


def test_a_gain_in_one_region_is_not_clear(truth):
    gt, dense = truth
    base = dense + 3.5
    local = base.copy()
    local[200:250, 300:350] = dense[200:250, 300:350]  # one tile of 150 made exact
    epe, bad3 = block_bootstrap(base, local, gt)
    assert epe.delta < 0 and bad3.delta < 0
    assert not epe.clear() and not bad3.clear() and epe.high == 0.0


def test_the_same_prediction_differs_by_nothing(truth):
    gt, dense = truth
    epe, bad3 = block_bootstrap(dense + 1.0, dense + 1.0, gt)
    assert (epe.delta, epe.low, epe.high, bad3.delta) == (0.0, 0.0, 0.0, 0.0)
    assert "EPE +0.000 px (95 % interval +0.000 to +0.000)" == epe.text()


def test_shapes_that_differ_are_refused(truth):
    gt, dense = truth
    with pytest.raises(ValueError, match="one H x W shape"):
        block_bootstrap(dense, dense[:-1], gt)
