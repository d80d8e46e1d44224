# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``StereoPredictor.from_pretrained`` runs the traced network by default (what
``make_predictor("trace", ...)`` runs), equal to the eager one within float tolerance."""

import ast
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from skimage.data import stereo_motorcycle

from edgestereo_ros.model import EdgeStereo, StereoPredictor, TracedEdgeStereo
from edgestereo_ros.stereo.backends import load_predictor

torch.set_num_threads(1)
MODEL = Path(__file__).resolve().parent.parent / "edgestereo_ros" / "model"


@pytest.fixture(scope="module")
def small_motorcycle():
    """Motorcycle at a quarter of its size (185 x 125): every part of the shipped network runs,
    the camera refinement included, in well under a second."""
    left, right, _ = stereo_motorcycle()
    size = (left.shape[1] // 4, left.shape[0] // 4)
    return tuple(cv2.resize(image, size, interpolation=cv2.INTER_AREA) for image in (left, right))


def test_from_pretrained_is_traced_by_default_and_equals_eager(small_motorcycle):
    traced = StereoPredictor.from_pretrained()
    eager = StereoPredictor.from_pretrained(backend="eager")
    assert isinstance(traced.model, TracedEdgeStereo) and isinstance(eager.model, EdgeStereo)
    assert traced.source == eager.source and traced.inference_scale == eager.inference_scale
    assert traced.camera_refinement_state == eager.camera_refinement_state == "on"
    for _ in range(2):  # the first pair traces the graph, the second runs it
        disp, edge = traced.predict(*small_motorcycle)
        expected_disp, expected_edge = eager.predict(*small_motorcycle)
        assert disp.shape == small_motorcycle[0].shape[:2] and np.abs(expected_disp).max() > 1
        # the tolerances of test_bench's test_backends_match_eager
        np.testing.assert_allclose(disp, expected_disp, atol=1e-3)
        np.testing.assert_allclose(edge, expected_edge, atol=1e-5)


def test_an_unknown_backend_names_the_choices(tiny_weights):
    with pytest.raises(ValueError, match="unknown backend 'compile'; expected one of trace, eager"):
        StereoPredictor.from_pretrained(tiny_weights, backend="compile")


def test_load_predictor_wraps_the_eager_network_once(tiny_weights):
    traced = load_predictor("trace", str(tiny_weights), inference_scale=0.5)
    # the network itself, not a traced one traced again
    assert isinstance(traced.model, TracedEdgeStereo) and all(
        type(net.model) is EdgeStereo for net in (traced.model.plain, traced.model.with_confidence)
    )
    eager = load_predictor("eager", str(tiny_weights))
    assert type(eager.model) is EdgeStereo
    assert traced.inference_scale == 0.5 and traced.source == eager.source == str(tiny_weights)


def _outside_model(module: str) -> bool:
    package, *rest = module.split(".")
    return package == "edgestereo_ros" and rest[:1] != ["model"]


def test_the_traced_predictor_runs_channels_last_weights(tiny_weights):
    """The predictor's channels_last conversion reaches the weights behind the traced graphs
    (a graph on contiguous weights converts them on every pair)."""
    traced = StereoPredictor.from_pretrained(tiny_weights, backend="trace")
    convs = [m for m in traced.model.modules() if isinstance(m, torch.nn.Conv2d)]
    assert convs and all(c.weight.is_contiguous(memory_format=torch.channels_last) for c in convs)


def test_the_model_subpackage_imports_nothing_of_the_package_outside_it():
    for path in sorted(MODEL.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [("." * node.level) + (node.module or "")]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            else:
                continue
            for name in names:
                outside = name.startswith("..") or _outside_model(name)
                assert not outside, f"model/{path.name}:{node.lineno} imports {name}"
