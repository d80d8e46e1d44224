# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``run_pair`` on the real Motorcycle pair with the shipped weights: the confidence output, and
``min_confidence`` marking pixels beside ``max_disparity_spread`` (ROS-free)."""

import cv2
import numpy as np
import pytest
import torch
from skimage.data import stereo_motorcycle

from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.stereo.invalidation import discontinuities
from edgestereo_ros.stereo.pipeline import OutputSelection, run_pair
from edgestereo_ros.stereo.reprojection import StereoCamera

torch.set_num_threads(1)
SIZE = (250, 370)  # half of Motorcycle: depth edges exist to mark
CAMERA = StereoCamera(fx=500.0, fy=500.0, cx=185.0, cy=125.0, baseline=0.1, cx_offset=0.0)


@pytest.fixture(scope="module")
def pair():
    left, right, _ = stereo_motorcycle()
    return tuple(
        cv2.resize(image, SIZE[::-1], interpolation=cv2.INTER_AREA) for image in (left, right)
    )


@pytest.fixture(scope="module")
def predictor():
    return StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, num_threads=1, backend="eager")


@pytest.fixture(scope="module")
def expected(predictor, pair):
    """disparity, edge and confidence as the predictor gives them, outside the pipeline."""
    return predictor.predict(*pair, confidence=True)


def test_confidence_is_asked_of_the_network_only_when_a_selection_needs_it(
    predictor, pair, expected, monkeypatch
):
    asked = []
    predict = predictor.predict

    def recording(left, right, confidence=False):
        asked.append(confidence)
        return predict(left, right, confidence=confidence)

    monkeypatch.setattr(predictor, "predict", recording)
    plain = run_pair(predictor, *pair, None, OutputSelection())
    assert plain.confidence is None and plain.invalid is None
    published = run_pair(predictor, *pair, None, OutputSelection(confidence=True))
    conf = published.confidence
    assert conf.shape == SIZE and conf.dtype == np.float32 and conf.std() > 0
    np.testing.assert_array_equal(conf, expected[2])
    assert published.invalid is None  # publishing it marks nothing
    masked = run_pair(predictor, *pair, None, OutputSelection(min_confidence=0.5))
    assert masked.confidence is None  # needed for the mask, not asked for as an output
    np.testing.assert_array_equal(masked.invalid, expected[2] < 0.5)
    assert asked == [False, True, True]
    assert set(plain.timings_ms) == set(masked.timings_ms) == {"inference"}


def test_min_confidence_and_max_disparity_spread_invalidate_depth_and_points(
    predictor, pair, expected
):
    selection = OutputSelection(
        depth=True, points=True, confidence=True, max_disparity_spread=2.0, min_confidence=0.5
    )
    result = run_pair(predictor, *pair, CAMERA, selection)
    disparity, _, confidence = expected
    low, marked = confidence < 0.5, discontinuities(disparity, 2.0)
    assert marked.any() and (low & ~marked).any() and (~low).any()
    np.testing.assert_array_equal(result.invalid, low | marked)
    behind = disparity <= 0.0  # NaN without any rule
    np.testing.assert_array_equal(np.isnan(result.depth), result.invalid | behind)
    np.testing.assert_array_equal(np.isnan(result.points).all(axis=2), result.invalid | behind)
    assert np.isfinite(result.points[~(result.invalid | behind)]).all()
    assert set(result.timings_ms) == {"inference", "depth/points2"}


def test_min_confidence_outside_zero_to_one_is_refused():
    for value in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"min_confidence must lie in \[0, 1\], got"):
            OutputSelection(min_confidence=value)
