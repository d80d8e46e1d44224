# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_fast.sh: the base pruned to stage S's camera-grid stages, then one phase-4 run
that trains only its camera refinement."""

from __future__ import annotations

from pathlib import Path

import torch
from model_fixtures import assert_rerun_skips, run_recipe

from edgestereo_ros.model import load_weights
from edgestereo_ros.training.prune import STAGE_S_CAMERA_GRID

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_fast.sh"


def test_the_fast_recipe_prunes_then_trains_the_refinement_alone(tmp_path):
    trained, meta = run_recipe(SCRIPT, tmp_path)
    assert {k: getattr(trained.config, k) for k in STAGE_S_CAMERA_GRID} == STAGE_S_CAMERA_GRID
    assert (meta["phase"], meta["dataset"]) == ("4", "synthetic")
    pruned, prune_meta = load_weights(tmp_path / "run" / "pruned.safetensors")
    assert prune_meta["pruned_from"] == "base.safetensors"
    before, after = pruned.state_dict(), trained.state_dict()
    assert torch.equal(before["backbone.conv1.0.0.weight"], after["backbone.conv1.0.0.weight"])
    name = "camera_refinement.block_quarter.body.0.0.weight"
    assert not torch.equal(before[name], after[name])
    finished = [tmp_path / "run" / n for n in ("pruned.safetensors", "phase4.safetensors")]
    assert_rerun_skips(SCRIPT, tmp_path, {}, finished, "trained:")


def test_prune_args_reach_the_prune(tmp_path):
    trained, _ = run_recipe(SCRIPT, tmp_path, env={"PRUNE_ARGS": "--no-half-step"})
    assert trained.config.camera_refinement_steps == (1, 0)
    assert trained.camera_refinement.block_half is None
