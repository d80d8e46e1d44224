# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The weights shipped in the package: they load by default and they see depth in a real pair.

Measured on the Middlebury 2014 Motorcycle pair that scikit-image ships (never trained on). At the
default inference scale (0.5): a baseline computed from the pair itself, the best constant disparity
(the median of the ground truth), a floor (stage N: EPE 1.862 px, bad-3 11.80 %) that every default
since has stayed within (a retrained default ships by its EPE on held-out synthetic scenes,
docs/MODEL.md; stage R2 did, 0.035 px behind stage Q here, and S 0.02 px ahead of R2), and the
project's target (EPE <= 2.0 px, bad-3 <= 12 %), met since stage M's camera refinement. The target
is also asserted at inference_scale 1.0, where the network runs on the camera's pixels itself.
docs/MODEL.md records the full numbers beside StereoSGBM.
"""

import numpy as np
import pytest
import torch

from edgestereo_ros.evaluation.metrics import disparity_metrics
from edgestereo_ros.model import StereoPredictor
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS

torch.set_num_threads(2)


@pytest.fixture(scope="module")
def motorcycle_result():
    from skimage.data import stereo_motorcycle

    left, right, gt = stereo_motorcycle()
    predictor = StereoPredictor.from_pretrained()
    disp, edge = predictor.predict(left, right)
    return predictor, gt, disp, edge


def test_shipped_weights_are_the_default_and_small():
    assert DEFAULT_WEIGHTS.is_file(), f"no weights shipped at {DEFAULT_WEIGHTS}"
    assert DEFAULT_WEIGHTS.stat().st_size <= 20 * 1024 * 1024


def test_default_predictor_is_lite_edgestereo(motorcycle_result):
    predictor, _, disp, edge = motorcycle_result
    assert predictor.model.config.preset == "lite" and predictor.model.config.edge
    assert disp.shape == (500, 741) and edge.shape == (500, 741)
    assert np.isfinite(disp).all() and disp.min() >= 0
    assert 0.0 <= edge.min() and edge.max() <= 1.0


def test_shipped_model_beats_the_best_constant_on_motorcycle(motorcycle_result):
    _, gt, disp, _ = motorcycle_result
    valid = np.isfinite(gt)
    model = disparity_metrics(disp, gt)
    constant = disparity_metrics(np.full_like(disp, np.median(gt[valid])), gt)
    assert model.epe < 0.6 * constant.epe, (model, constant)
    assert model.bad3 < constant.bad3, (model, constant)
    # depth order: the floor near the camera (bottom rows) is nearer than the back wall (top rows)
    assert np.median(disp[-60:]) > np.median(disp[:60]) + 10


def test_shipped_model_stays_within_the_stage_n_floor(motorcycle_result):
    _, gt, disp, _ = motorcycle_result
    model = disparity_metrics(disp, gt)
    assert model.epe <= 1.862 and model.bad3 <= 11.80, model


def test_shipped_weights_meet_the_required_accuracy_at_the_default_scale(motorcycle_result):
    predictor, gt, disp, _ = motorcycle_result
    assert predictor.inference_scale == 0.5 and predictor.refines_on_camera_grid
    assert predictor.step_median_state == "on (8 px, colour weights)"
    model = disparity_metrics(disp, gt)
    assert model.epe <= 2.0 and model.bad3 <= 12.0, model


def test_shipped_weights_meet_the_required_accuracy_at_full_resolution():
    from skimage.data import stereo_motorcycle

    left, right, gt = stereo_motorcycle()
    disp, _ = StereoPredictor.from_pretrained(inference_scale=1.0).predict(left, right)
    model = disparity_metrics(disp, gt)
    assert model.epe <= 2.0 and model.bad3 <= 12.0, model


def test_uint8_uint16_and_float_inputs_give_one_disparity(motorcycle_result):
    """uint8 pairs are resized before they become float (the fast path); every input type
    must still give the disparity of the float pipeline, to a small fraction of a pixel."""
    from skimage.data import stereo_motorcycle

    predictor, _, from_uint8, _ = motorcycle_result
    left, right, _ = stereo_motorcycle()
    from_float, _ = predictor.predict(
        left.astype(np.float32) / 255.0, right.astype(np.float32) / 255.0
    )
    from_uint16, _ = predictor.predict(left.astype(np.uint16) * 257, right.astype(np.uint16) * 257)
    assert np.abs(from_uint16 - from_float).max() < 1e-3
    difference = np.abs(from_uint8 - from_float)
    assert difference.mean() < 0.1 and np.percentile(difference, 99) < 0.5, (
        difference.mean(),
        difference.max(),
    )


def test_the_shipped_confidence_ranks_the_errors_better_than_the_spread():
    """At StereoSGBM_3WAY's own density on Motorcycle (87 %, bench/sparse_accuracy.py), the most
    confident pixels hold fewer bad-3 errors than the smallest-spread ones and than SGBM's."""
    from skimage.data import stereo_motorcycle

    from edgestereo_ros.evaluation import SGBM
    from edgestereo_ros.model.confidence import spread_confidence

    left, right, gt = stereo_motorcycle()
    predictor = StereoPredictor.from_pretrained()
    disp, _, confidence = predictor.predict(left, right, confidence=True)
    assert predictor.confidence_source == "head"
    valid = np.isfinite(gt)
    sgbm = SGBM(64, fill=False)(left, right)
    with np.errstate(invalid="ignore"):
        sgbm_kept = np.isfinite(sgbm) & (sgbm > 0) & valid
    count = int(sgbm_kept.sum())

    def bad3_of_most(score):
        order = np.argsort(-score[valid], kind="stable")[:count]
        return float((np.abs(disp - gt)[valid][order] > 3).mean())

    spread = spread_confidence(torch.from_numpy(disp)[None, None])[0, 0].numpy()
    sgbm_bad3 = float((np.abs(sgbm - gt)[sgbm_kept] > 3).mean())
    assert bad3_of_most(confidence) < min(bad3_of_most(spread), sgbm_bad3)


def test_the_fast_weights_load_by_name_and_see_depth_in_stage_s_time_architecture():
    """'fast' selects the second shipped file: stage S's camera-grid stages (no convex
    upsampling, search, further steps or step median), within the project's target and
    within 0.05 px and 0.2 points of its own Motorcycle score at the default scale (docs/MODEL.md,
    "A network in stage S's time": 1.726 px, 11.19 %)."""
    from skimage.data import stereo_motorcycle

    from edgestereo_ros.model.predictor import SHIPPED_WEIGHTS, shipped_or_path
    from edgestereo_ros.training.prune import STAGE_S_CAMERA_GRID

    assert shipped_or_path("fast") == SHIPPED_WEIGHTS["fast"] and SHIPPED_WEIGHTS["fast"].is_file()
    assert shipped_or_path("my.safetensors").name == "my.safetensors"
    predictor = StereoPredictor.from_pretrained("fast")
    assert predictor.source == str(SHIPPED_WEIGHTS["fast"])
    config = predictor.model.config
    assert {k: getattr(config, k) for k in STAGE_S_CAMERA_GRID} == STAGE_S_CAMERA_GRID
    assert predictor.step_median_state == "not in the weights"
    left, right, gt = stereo_motorcycle()
    model = disparity_metrics(predictor.predict(left, right)[0], gt)
    assert model.epe <= 1.776 and model.bad3 <= 11.39, model


def test_the_quarter_weights_load_by_name_and_match_on_a_quarter_of_the_camera():
    """'quarter' selects the network trained from scratch (issue 20): the ``quarter`` preset on
    the camera's own pixels, its correlation on 1/4 of the camera, the step median on; within
    0.05 px and 0.2 points of its own Motorcycle score (docs/MODEL.md, "The quarter network":
    1.618 px, 9.82 %), and so within issue 20's bar (1.65 px, 10.5 %)."""
    from skimage.data import stereo_motorcycle

    from edgestereo_ros.model.predictor import SHIPPED_WEIGHTS

    predictor = StereoPredictor.from_pretrained("quarter")
    assert predictor.source == str(SHIPPED_WEIGHTS["quarter"])
    config = predictor.model.config
    assert config.preset == "quarter" and config.edge and config.convex_upsampling
    assert predictor.inference_scale == 1.0 and not predictor.refines_on_camera_grid
    assert predictor.step_median_state == "on (8 px, colour weights)"
    left, right, gt = stereo_motorcycle()
    model = disparity_metrics(predictor.predict(left, right)[0], gt)
    assert model.epe <= 1.668 and model.bad3 <= 10.02, model
