# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""scripts/train_phase5_soup.sh: phase-5 runs, one per entry DATASET:SEED of RUNS, and the mean
of their weights."""

from __future__ import annotations

from pathlib import Path

import torch
from model_fixtures import assert_rerun_skips, run_recipe

from edgestereo_ros.model import load_weights

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "train_phase5_soup.sh"


def test_the_soup_is_the_mean_of_its_runs_and_finished_runs_are_skipped(tmp_path):
    runs = {"RUNS": "synthetic:3 synthetic-mix:4"}
    wide = ("--max-disparity", "10", "160", "--range-prior", "log-uniform")  # TRAIN_ARGS: every run
    soup, meta = run_recipe(SCRIPT, tmp_path, env=runs, weights="soup.safetensors", args=wide)
    run = tmp_path / "run"
    trained = [load_weights(run / f"run{i}" / "phase5.safetensors") for i in (1, 2)]
    assert [m["dataset"] for _, m in trained] == ["synthetic", "synthetic-mix"]
    assert all(
        (m["max_disparity"], m["range_prior"]) == ("10 160", "log-uniform") for _, m in trained
    )
    assert (meta["max_disparity"], meta["range_prior"]) == ("10 160", "log-uniform")
    first, second = (m.state_dict() for m, _ in trained)
    name = "camera_refinement.block_quarter.body.0.0.weight"
    assert not torch.equal(first[name], second[name])
    torch.testing.assert_close(soup.state_dict()[name], (first[name] + second[name]) / 2)
    finished = [run / f"run{i}" / "phase5.safetensors" for i in (1, 2)]
    assert_rerun_skips(SCRIPT, tmp_path, runs, finished, "2 runs")


def test_one_run_is_its_own_soup_and_keeps_its_range_scope(tmp_path):
    wide = ("--max-disparity", "10", "160", "--range-prior", "log-uniform", "--range-scope", "v2")
    env = {"RUNS": "synthetic-mix:5"}
    soup, meta = run_recipe(SCRIPT, tmp_path, env=env, weights="soup.safetensors", args=wide)
    run, _ = load_weights(tmp_path / "run" / "run1" / "phase5.safetensors")
    assert (meta["dataset"], meta["range_scope"]) == ("synthetic-mix", "v2")
    for name, value in run.state_dict().items():
        torch.testing.assert_close(soup.state_dict()[name], value)
