# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_refinement_steps.sh, the recipe of the further 1/4 step, run at two
iterations on a tiny base and a photo directory of two of scikit-image's photographs."""

from __future__ import annotations

from pathlib import Path

from model_fixtures import run_recipe

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_refinement_steps.sh"


def test_the_script_grows_the_refinement_by_a_quarter_step_and_trains_it(tmp_path):
    model, meta = run_recipe(SCRIPT, tmp_path)
    assert meta["phase"] == "4" and model.config.camera_refinement_steps == (2, 1)
    grown = model.camera_refinement.steps_quarter[0].out.weight
    assert grown.abs().sum() > 0, "the new step stayed at zero"
