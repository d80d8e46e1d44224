# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo prune`` (training/prune.py): a network cut back to stage S's camera-grid stages,
through the real CLI and files."""

from __future__ import annotations

import numpy as np
import torch
from model_fixtures import REFINED, tiny_model, with_random_outputs
from test_refinement_search import camera_pair

from edgestereo_ros.model import StereoPredictor, count_gflops, load_weights, save_weights
from edgestereo_ros.tools.cli import main
from edgestereo_ros.training import train as train_module
from edgestereo_ros.training.prune import STAGE_S_CAMERA_GRID, pruned

torch.set_num_threads(1)

GROWN = dict(
    REFINED,
    camera_refinement_steps=(2, 1),
    camera_refinement_search=12,
    camera_refinement_half_depth=2,
    convex_upsampling=4,
    confidence_head=4,
    step_median=3,
)


def test_pruning_undoes_every_growth_flag_exactly():
    base = with_random_outputs(tiny_model(**REFINED, confidence_head=4), seed=4)
    grown = train_module.with_refinement_steps(base, (2, 1))
    grown = train_module.with_refinement_search(grown, 12)
    grown = train_module.with_refinement_half_depth(grown, 2)
    grown = train_module.with_convex_upsampling(grown, 4)
    expected = base.state_dict()
    with torch.no_grad():  # as if trained: the grown parts and the search's two input channels
        for name, parameter in grown.named_parameters():
            if name not in expected:
                parameter.normal_()
        grown.camera_refinement.block_quarter.body[0][0].weight[:, -2:].normal_()
    cut = pruned(grown)
    assert cut.config == base.config
    for name, tensor in cut.state_dict().items():
        assert torch.equal(tensor, expected[name]), name


def test_prune_writes_stage_s_stages_that_keep_the_source_tensors_and_run(tmp_path):
    source = with_random_outputs(tiny_model(**GROWN), seed=2)
    path = save_weights(source, tmp_path / "full.safetensors", {"phase": "5"})
    out = tmp_path / "fast.safetensors"
    assert main(["prune", str(path), str(out)]) == 0
    cut, meta = load_weights(out)
    assert {k: getattr(cut.config, k) for k in STAGE_S_CAMERA_GRID} == STAGE_S_CAMERA_GRID
    assert meta["phase"] == "5" and meta["pruned_from"] == "full.safetensors"
    first = "camera_refinement.block_quarter.body.0.0.weight"
    kept = cut.state_dict()[first]
    # the search's offset and cost were the last two input channels
    assert kept.shape[1] == source.state_dict()[first].shape[1] - 2
    assert torch.equal(kept, source.state_dict()[first][:, :-2])
    assert torch.equal(cut.backbone.conv1[0][0].weight, source.backbone.conv1[0][0].weight)
    assert count_gflops(cut, 96, 160) < count_gflops(source, 96, 160)
    left, right = camera_pair(8)
    disparity, edge, confidence = StereoPredictor.from_pretrained(out, 1).predict(
        left, right, confidence=True
    )
    assert disparity.shape == edge.shape == confidence.shape == left.shape[:2]
    assert np.isfinite(disparity).all() and disparity.max() > 1.0


def test_prune_refuses_a_network_without_camera_refinement(tmp_path, capsys):
    path = save_weights(tiny_model(), tmp_path / "plain.safetensors")
    assert main(["prune", str(path), str(tmp_path / "out.safetensors")]) == 2
    err = capsys.readouterr().err
    assert "edgestereo prune: error:" in err and "plain.safetensors" in err
    assert "no camera refinement" in err
    assert not (tmp_path / "out.safetensors").exists()
