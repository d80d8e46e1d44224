# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_lite.sh, the lite recipe from scratch, run end to end at two iterations a phase.

The real recipe takes hours; this proves that its five phases chain (each starts from the
weights the previous one wrote), that the result is a lite network with its camera
refinement trained in phase 5, and that a rerun skips finished phases and resumes an
unfinished one from its checkpoint.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

from edgestereo_ros.model import load_weights

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_lite.sh"
# phase 5 needs crops that stay multiples of 64 at scale 0.5
SMOKE = ["--iterations", "2", "--crop", "128", "128", "--batch-size", "1"]


def _run(out: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHON": sys.executable, "THREADS": "1"}
    return subprocess.run(
        ["bash", str(SCRIPT), str(out), *SMOKE],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def _log(out: Path, phase: int) -> list[dict]:
    with open(out / f"phase{phase}_log.csv") as f:
        return list(csv.DictReader(f))


def test_the_recipe_runs_its_five_phases_in_order_and_resumes(tmp_path):
    out = tmp_path / "lite"
    result = _run(out)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"trained: {out / 'phase5.safetensors'}" in result.stdout
    for phase in range(1, 6):
        _, meta = load_weights(out / f"phase{phase}.safetensors")
        assert meta["phase"] == str(phase) and meta["iterations"] == "2"
        assert [int(row["step"]) for row in _log(out, phase)] == [1, 2]
    model, _ = load_weights(out / "phase5.safetensors")
    assert model.config.preset == "lite" and model.camera_refinement is not None
    refined = load_weights(out / "phase4.safetensors")[0].camera_refinement.state_dict()
    joint = model.camera_refinement.state_dict()
    assert any(not refined[name].equal(joint[name]) for name in joint), (
        "phase 5 left the refinement untouched"
    )

    finished = {
        phase: (out / f"phase{phase}.safetensors").stat().st_mtime_ns for phase in range(1, 5)
    }
    trained_rows = _log(out, 5)
    (out / "phase5.safetensors").unlink()
    again = _run(out)
    assert again.returncode == 0, again.stderr[-3000:]
    assert {
        phase: (out / f"phase{phase}.safetensors").stat().st_mtime_ns for phase in range(1, 5)
    } == finished
    assert (out / "phase5.safetensors").is_file()
    # resumed at step 2 of 2: a second run would log its own seconds per step
    assert _log(out, 5) == trained_rows
