# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The image-guided weighted median at disparity steps (model/weighted_median.py) and the
predictor's ``step_median``."""

import dataclasses

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from model_fixtures import REFINED, motorcycle_quarter, tiny_model, with_random_outputs

from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.evaluation import depth_steps
from edgestereo_ros.model import EdgeStereoConfig, StereoPredictor, save_weights
from edgestereo_ros.model.predictor import image_to_tensor
from edgestereo_ros.model.weighted_median import step_band, weighted_median_at_steps

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def scene():
    """A rendered scene with photographs on its layers, whose true disparity is blurred across
    its steps as a coarse estimate upsampled blurs it."""
    settings = SceneSettings(photometric=False, photo_probability=1.0, max_disparity=(30, 40))
    scene = render_scene(seed=5, index=3, settings=settings)
    truth = torch.from_numpy(scene["disparity"])
    blurred = F.avg_pool2d(truth[None, None], 7, 1, 3, count_include_pad=False)[0, 0]
    return scene, truth, blurred


def _epe(disparity, truth, mask):
    return float((disparity - truth).abs()[mask].mean())


def test_the_median_moves_blurred_steps_back_onto_the_image_edges(scene):
    data, truth, blurred = scene
    out = weighted_median_at_steps(blurred, image_to_tensor(data["left"]), radius=8)
    near = torch.from_numpy(depth_steps(data["disparity"]))
    assert near.float().mean() > 0.05  # the scene has steps to fix
    before, after = _epe(blurred, truth, near), _epe(out, truth, near)
    assert after < 0.7 * before, (before, after)


def test_pixels_away_from_the_steps_keep_their_disparity(scene):
    data, _, blurred = scene
    out = weighted_median_at_steps(blurred, image_to_tensor(data["left"]), radius=8)
    band = step_band(blurred)
    assert 0 < band.float().mean() < 0.5
    assert torch.equal(out[~band], blurred[~band])
    assert not torch.equal(out[band], blurred[band])


def test_a_slanted_plane_has_no_step_and_passes_unchanged():
    left, _ = motorcycle_quarter()
    height, width = left.shape[:2]
    plane = torch.linspace(10, 60, width).expand(height, width).contiguous()
    assert not step_band(plane).any()
    assert torch.equal(weighted_median_at_steps(plane, image_to_tensor(left), 8), plane)


def test_each_output_is_one_of_the_window_values(scene):
    data, _, blurred = scene
    out = weighted_median_at_steps(blurred, image_to_tensor(data["left"]), radius=4)
    changed = (out != blurred).nonzero()
    y, x = changed[len(changed) // 2].tolist()
    window = blurred[max(y - 4, 0) : y + 5, max(x - 4, 0) : x + 5]
    assert (window == out[y, x]).any()


def test_uint8_and_float_images_give_the_same_median(scene):
    data, _, blurred = scene
    as_float = weighted_median_at_steps(blurred, image_to_tensor(data["left"]), radius=8)
    as_uint8 = torch.from_numpy(data["left"]).permute(2, 0, 1)[None]
    assert torch.equal(weighted_median_at_steps(blurred, as_uint8, radius=8), as_float)


def _reference_median(disparity, image, radius, y, x):
    """The weighted median at (y, x) from edge-padded numpy arrays, the module's formula."""
    steps = np.round(np.linspace(-radius, radius, 5)).astype(int)
    padded_d = np.pad(disparity, radius, mode="edge")
    padded_i = np.pad(image, ((radius, radius), (radius, radius), (0, 0)), mode="edge")
    rows, cols = y + radius + steps[:, None], x + radius + steps[None]
    values = padded_d[rows, cols].ravel()
    difference = padded_i[rows, cols].reshape(-1, 3) - image[y, x]
    weights = np.exp(-(difference**2).mean(axis=1) / (2 * (9.0 / 255.0) ** 2))
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order])
    return values[order][min(int((cumulative < cumulative[-1] / 2).sum()), len(values) - 1)]


def test_samples_beyond_the_border_repeat_the_edge_pixel():
    left, _ = motorcycle_quarter()
    height, width = left.shape[:2]
    rows, cols = np.mgrid[:height, :width]
    blocks = 10.0 + 20.0 * (((rows // 24) + (cols // 24)) % 2)  # steps reach every border
    disparity = F.avg_pool2d(torch.tensor(blocks, dtype=torch.float32)[None, None], 5, 1, 2)[0, 0]
    out = weighted_median_at_steps(disparity, image_to_tensor(left), radius=8).numpy()
    image = left.astype(np.float32) / 255.0
    band = step_band(disparity).numpy()
    for border in (band[:8], band[-8:], band[:, :8], band[:, -8:]):
        assert border.sum() > 10
    edge = np.ones_like(band)
    edge[8:-8, 8:-8] = False
    for y, x in np.argwhere(band & edge)[::7]:
        expected = _reference_median(disparity.numpy(), image, 8, y, x)
        assert out[y, x] == pytest.approx(expected, abs=1e-5), (y, x)


def test_bad_sizes_and_radii_are_refused(scene):
    data, _, blurred = scene
    image = image_to_tensor(data["left"])
    with pytest.raises(ValueError, match="radius"):
        weighted_median_at_steps(blurred, image, 0)
    with pytest.raises(ValueError, match="differ in size"):
        weighted_median_at_steps(blurred[:, :-1], image, 8)
    with pytest.raises(ValueError, match="step_median"):
        EdgeStereoConfig(step_median=-1)


def test_configs_written_before_the_field_load_without_a_median():
    stored = dataclasses.asdict(EdgeStereoConfig())
    del stored["step_median"]
    assert EdgeStereoConfig.from_dict(stored).step_median == 0


def test_the_predictor_runs_the_weights_median_and_can_switch_it_off():
    left, right = motorcycle_quarter()
    model = with_random_outputs(tiny_model(**REFINED, step_median=8)).eval()
    plain = StereoPredictor(model, inference_scale=0.5)
    plain.applies_step_median = False
    assert not plain.applies_step_median
    disparity = plain.predict(left, right)[0]
    predictor = StereoPredictor(model, inference_scale=0.5)
    assert predictor.applies_step_median
    expected = weighted_median_at_steps(torch.from_numpy(disparity), image_to_tensor(left), 8)
    assert not np.array_equal(expected.numpy(), disparity)  # the random network has steps
    assert np.array_equal(predictor.predict(left, right)[0], expected.numpy())
    without = StereoPredictor(with_random_outputs(tiny_model(**REFINED)).eval())
    without.applies_step_median = True  # weights without a median have none to switch on
    assert not without.applies_step_median


def _published(rig, index):
    msg = rig.messages("disparity_image")[index]
    return np.frombuffer(msg.data, np.float32).reshape(msg.height, msg.width)


def test_the_node_runs_the_median_reports_it_and_switches_it_off(make_rig, tmp_path):
    from rclpy.parameter import Parameter

    model = with_random_outputs(tiny_model(**REFINED, step_median=8))
    rig = make_rig(save_weights(model, tmp_path / "median.safetensors"), inference_workers=1)
    left, right = motorcycle_quarter()
    rig.send_pair(10**9, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity_image")) == 1)
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert values["step median"] == "on (8 px, colour weights)"
    rig.node.set_parameters([Parameter("step_median", value=False)])
    rig.send_pair(2 * 10**9, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity_image")) == 2)
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "2")
    assert values["step median"] == "off (step_median false)"
    on, off = _published(rig, 0), _published(rig, 1)
    band = step_band(torch.from_numpy(off)).numpy()
    assert np.array_equal(on[~band], off[~band]) and not np.array_equal(on[band], off[band])


def test_weights_without_a_median_say_so_in_the_diagnostics(make_rig):
    rig = make_rig()
    rig.send_pair(10**9, *motorcycle_quarter())
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert values["step median"] == "not in the weights"


def test_confidence_weighting_multiplies_the_heads_confidence_into_the_weights():
    left, right = motorcycle_quarter()
    head = dict(REFINED, confidence_head=4, step_median=8)
    predictor = StereoPredictor(with_random_outputs(tiny_model(**head)).eval(), inference_scale=0.5)
    predictor.applies_step_median = False
    plain, _, confidence = predictor.predict(left, right, confidence=True)
    predictor.applies_step_median = True
    colour = predictor.predict(left, right)[0]
    predictor.step_median_weighting = "confidence"
    assert predictor.step_median_weighting == "confidence"
    assert predictor.step_median_state == "on (8 px, confidence weights)"
    weighted = predictor.predict(left, right)[0]
    expected = weighted_median_at_steps(
        torch.from_numpy(plain), image_to_tensor(left), 8, torch.from_numpy(confidence)
    )
    assert np.array_equal(weighted, expected.numpy()) and not np.array_equal(weighted, colour)
    # asking for the confidence as well changes neither map
    again, _, confidence_again = predictor.predict(left, right, confidence=True)
    assert np.array_equal(again, weighted) and np.array_equal(confidence_again, confidence)


def test_confidence_weighting_without_a_head_falls_back_to_colour():
    left, right = motorcycle_quarter()
    model = with_random_outputs(tiny_model(**REFINED, step_median=8)).eval()
    predictor = StereoPredictor(model, inference_scale=0.5)
    colour = predictor.predict(left, right)[0]
    predictor.step_median_weighting = "confidence"
    assert predictor.step_median_weighting == "colour"
    assert np.array_equal(predictor.predict(left, right)[0], colour)
    with pytest.raises(ValueError, match="expected one of"):
        predictor.step_median_weighting = "depth"


def test_the_node_switches_the_weighting_and_refuses_unknown_ones(make_rig, tmp_path):
    from rclpy.parameter import Parameter

    model = with_random_outputs(tiny_model(**REFINED, confidence_head=4, step_median=8))
    rig = make_rig(save_weights(model, tmp_path / "head.safetensors"), inference_workers=1)
    result = rig.node.set_parameters([Parameter("step_median_weighting", value="depth")])[0]
    assert not result.successful and "step_median_weighting" in result.reason
    rig.node.set_parameters([Parameter("step_median_weighting", value="confidence")])
    rig.send_pair(10**9, *motorcycle_quarter())
    _, values = rig.wait_status(lambda v: v.get("pairs published") == "1")
    assert values["step median"] == "on (8 px, confidence weights)"
