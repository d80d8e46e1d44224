# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""target_rate_hz: the operating points, the controller against a simulated load, and the node
holding a rate over DDS."""

import numpy as np
import pytest
import torch
from conftest import random_pair
from model_fixtures import REFINED, tiny_model
from rclpy.parameter import Parameter

from edgestereo_ros.model import save_weights
from edgestereo_ros.stereo.rate_control import OperatingPoint, RateController, operating_points

DEFAULT = OperatingPoint(0.5, True)


def test_the_ladder_runs_from_the_default_to_the_cheapest():
    points = operating_points(0.5, 0.25, refinement=True)
    assert points[0] == DEFAULT and points[-1] == OperatingPoint(0.25, False)
    assert [p.scale for p in points[:-1]] == [0.5, 0.45, 0.4, 0.35, 0.3, 0.25]
    costs = [p.relative_cost(DEFAULT) for p in points]
    assert costs[0] == 1.0 and all(a > b for a, b in zip(costs, costs[1:]))
    assert operating_points(0.5, 0.5, refinement=False) == (OperatingPoint(0.5, False),)
    with pytest.raises(ValueError, match="min_inference_scale"):
        operating_points(0.5, 0.05, True)


def test_the_step_median_is_the_first_thing_given_up():
    points = operating_points(0.5, 0.4, refinement=True, median=True)
    default = points[0]
    assert default == OperatingPoint(0.5, True, True)
    assert points[1] == OperatingPoint(0.5, True, False)
    assert not any(p.median for p in points[1:]) and points[-1] == OperatingPoint(0.4, False)
    costs = [p.relative_cost(default) for p in points]
    assert costs[0] == 1.0 and all(a > b for a, b in zip(costs, costs[1:]))
    assert costs[1] == pytest.approx(0.85)


def _run(controller: RateController, base_ms, steps: int, seed: int = 0) -> list[int]:
    """Pairs whose time is ``base_ms(step)`` x the point's true cost, with 10 % noise."""
    rng = np.random.default_rng(seed)
    levels = []
    for step in range(steps):
        cost = controller.point.relative_cost(controller.points[0])
        controller.update(base_ms(step) * cost * rng.uniform(0.9, 1.1))
        levels.append(controller.level)
    return levels


def test_it_steps_down_to_hold_the_rate_then_stays():
    points = operating_points(0.5, 0.25, True)
    controller = RateController(10.0, points)  # 10 Hz with pairs of 150 ms at the default
    levels = _run(controller, lambda _: 150.0, 400)
    settled = levels[-1]
    assert settled > 0
    cost = points[settled].relative_cost(DEFAULT)
    assert 1000.0 / (150.0 * cost * 1.1) >= 10.0  # the point it chose holds 10 Hz
    assert len(set(levels[200:])) == 1  # and it does not oscillate
    assert controller.changes == settled


def test_it_climbs_back_when_the_load_falls_and_never_above_the_default():
    controller = RateController(10.0, operating_points(0.5, 0.25, True))
    levels = _run(controller, lambda step: 150.0 if step < 300 else 40.0, 700)
    assert levels[299] > 0 and levels[-1] == 0
    assert min(levels) == 0


def test_an_unreachable_target_ends_at_the_cheapest_point():
    controller = RateController(1000.0, operating_points(0.5, 0.3, True))
    levels = _run(controller, lambda _: 150.0, 200)
    assert levels[-1] == len(controller.points) - 1


def test_node_holds_a_rate_and_reports_it(make_rig, tmp_path):
    torch.manual_seed(0)
    refined = save_weights(tiny_model(**REFINED), tmp_path / "refined.safetensors")
    rig = make_rig(refined, target_rate_hz=1000.0, min_inference_scale=0.4, inference_workers=1)
    left, right = random_pair(96, 128, 4)
    for i in range(60):
        rig.send_pair(10**9 + i * 10**7, left, right)
        rig.wait_for(lambda: len(rig.messages("disparity")) > i, timeout=5)
        if rig.node.rate_control.level == len(rig.node.rate_control.points) - 1:
            break
    _, values = rig.wait_status(lambda v: v.get("inference scale") == "0.4")
    assert values["rate control"].startswith("target 1000 Hz: point 4 of 4")
    assert values["camera refinement"].startswith("off")
    rig.node.set_parameters([Parameter("target_rate_hz", value=0.0)])
    _, values = rig.wait_status(lambda v: v.get("rate control") == "off")
    assert values["inference scale"] == f"{rig.node.predictor.model.config.inference_scale:g}"
    assert values["camera refinement"] == "on"


def test_a_load_on_the_edge_between_two_points_does_not_oscillate():
    """2 workers at 110 ms a pair (18 Hz) against 15 Hz, with 25 % noise: the case that made an
    earlier controller change 16 times in 30 s."""
    controller = RateController(15.0, operating_points(0.5, 0.4, True), workers=2)
    rng = np.random.default_rng(3)
    for _ in range(2000):  # about 2 minutes of pairs
        cost = controller.point.relative_cost(controller.points[0])
        controller.update(
            110.0 * cost * rng.uniform(0.75, 1.25) * (1.3 if rng.random() < 0.1 else 1)
        )
    assert controller.changes <= 6


def test_node_gives_up_the_step_median_first_and_restores_it(make_rig, tmp_path):
    torch.manual_seed(0)
    model = tiny_model(**REFINED, step_median=8)
    weights = save_weights(model, tmp_path / "median.safetensors")
    rig = make_rig(weights, target_rate_hz=1000.0, min_inference_scale=0.45, inference_workers=1)
    left, right = random_pair(96, 128, 4)
    assert rig.node.rate_control.points[0].median and rig.node.predictor.applies_step_median
    for i in range(60):
        rig.send_pair(10**9 + i * 10**7, left, right)
        rig.wait_for(lambda: len(rig.messages("disparity")) > i, timeout=5)
        if rig.node.rate_control.level >= 1:
            break
    _, values = rig.wait_status(lambda v: v.get("step median") == "off (target_rate_hz)")
    assert values["inference scale"] == "0.5"  # the median went before the scale
    rig.node.set_parameters([Parameter("target_rate_hz", value=0.0)])
    _, values = rig.wait_status(lambda v: v.get("rate control") == "off")
    assert values["step median"] == "on (8 px, colour weights)"
