# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_refinement_steps.sh, the recipe of the further 1/4 step, run at two
iterations on a tiny base and a photo directory of two of scikit-image's photographs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
from model_fixtures import REFINED, tiny_model, with_random_outputs
from skimage import data

from edgestereo_ros.model import load_weights, save_weights

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_refinement_steps.sh"


def test_the_script_grows_the_refinement_by_a_quarter_step_and_trains_it(tmp_path):
    photos = tmp_path / "photos"
    photos.mkdir()
    for name in ("astronaut", "coffee"):
        rgb = getattr(data, name)()
        cv2.imwrite(str(photos / f"{name}.jpg"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    (photos / "SOURCES.tsv").write_text("file\tpackage\n")
    base = save_weights(
        with_random_outputs(tiny_model(**REFINED, convex_upsampling=4)),
        tmp_path / "base.safetensors",
    )
    env = {**os.environ, "PYTHON": sys.executable, "THREADS": "1", "BASE": str(base)}
    result = subprocess.run(
        ["bash", str(SCRIPT), str(tmp_path / "run"), str(photos)]
        + ["--iterations", "2", "--crop", "128", "128", "--batch-size", "1", "--workers", "0"],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    model, meta = load_weights(tmp_path / "run" / "phase4.safetensors")
    assert meta["phase"] == "4" and model.config.camera_refinement_steps == (2, 1)
    grown = model.camera_refinement.steps_quarter[0].out.weight
    assert grown.abs().sum() > 0, "the new step stayed at zero"
