# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_quarter.sh, the quarter preset from scratch, at two iterations a phase: its
three phases chain, a spent MINUTES budget stops it before a phase, and a rerun skips what is
done."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
from skimage import data

from edgestereo_ros.model import load_weights

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_quarter.sh"
SMOKE = ["--iterations", "2", "--crop", "128", "128", "--batch-size", "1", "--workers", "0"]


def _photos(root: Path) -> Path:
    photos = root / "photos"
    photos.mkdir()
    for name in ("astronaut", "coffee"):
        cv2.imwrite(
            str(photos / f"{name}.jpg"), cv2.cvtColor(getattr(data, name)(), cv2.COLOR_RGB2BGR)
        )
    (photos / "SOURCES.tsv").write_text("file\tpackage\n")
    return photos


def _run(out: Path, photos: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", str(SCRIPT), str(out), str(photos), *SMOKE, *args],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "PYTHON": sys.executable, "THREADS": "1", **env},
    )


def test_the_recipe_chains_its_phases_stops_on_its_budget_and_skips_what_is_done(tmp_path):
    photos, out = _photos(tmp_path), tmp_path / "quarter"
    spent = _run(out, photos, MINUTES="0")
    assert spent.returncode == 0, spent.stderr[-3000:]
    assert "stopped after MINUTES=0" in spent.stdout and not out.exists()

    result = _run(out, photos)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"trained: {out / 'phase3.safetensors'}" in result.stdout
    for phase in (1, 2, 3):
        model, meta = load_weights(out / f"phase{phase}.safetensors")
        assert meta["phase"] == str(phase) and meta["iterations"] == "2"
        assert model.config.preset == "quarter" and meta["dataset"] == "synthetic-mix"
    finished = {p: p.stat().st_mtime_ns for p in out.glob("phase*.safetensors")}
    again = _run(out, photos)
    assert again.returncode == 0 and "trained:" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in out.glob("phase*.safetensors")} == finished


def test_a_failed_phase_fails_the_script(tmp_path):
    # a crop that is no multiple of 64 is refused by the first phase
    result = _run(tmp_path / "quarter", _photos(tmp_path), "--crop", "100", "128")
    assert result.returncode != 0 and "stopped after" not in result.stdout
