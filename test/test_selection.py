# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""The selection rule for new default weights, and the held-out sets it scores."""

import dataclasses
import json

import numpy as np
import pytest

from edgestereo_ros.evaluation.evaluate import open_pairs
from edgestereo_ros.evaluation.selection import SELECTION_SETS, Score, seed_spread, verdict
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.tools.cli import main


def _scores(weights: str, epe: float = 2.0, bad3: float = 10.0) -> list[Score]:
    return [
        Score(weights, spec, scale, scale != 1.0, epe, bad3)
        for scale in (0.5, 1.0)
        for spec in SELECTION_SETS
    ]


def _with(scores: list[Score], dataset: str, at_default: bool, **changes) -> list[Score]:
    return [
        dataclasses.replace(s, **changes)
        if (s.dataset, s.at_default) == (dataset, at_default)
        else s
        for s in scores
    ]


def test_a_candidate_better_everywhere_passes():
    assert verdict(_scores("base"), _scores("new", epe=1.9, bad3=9.0)).passes


def test_motorcycle_alone_or_one_worse_split_fails_it():
    base, better = _scores("base"), _scores("new", epe=1.9, bad3=9.0)
    worse_bad3 = _with(better, "motorcycle", True, bad3=10.5)
    result = verdict(base, worse_bad3)
    assert not result.passes and "motorcycle at scale default" in result.reasons[0]
    thin_worse = _with(better, "synthetic:thin", False, epe=2.05)
    result = verdict(base, thin_worse)
    assert not result.passes and result.reasons == (
        "worse on synthetic:thin at scale 1 (EPE 2.050 vs 2.000, bad-3 9.00 vs 10.00)",
    )
    # within the noise margin a split does not count as worse
    assert verdict(base, _with(better, "synthetic:thin", False, epe=2.01)).passes


def test_seed_spread_is_the_range_of_the_runs_on_motorcycle_at_each_scale():
    runs = [
        _with(_scores("a", epe=1.52, bad3=9.4), "motorcycle", False, epe=1.30, bad3=8.0),
        _with(_scores("b", epe=1.47, bad3=9.6), "motorcycle", False, epe=1.38, bad3=8.5),
        _scores("c", epe=1.50, bad3=9.5),  # 1.50 / 9.5 at scale 1 too
    ]
    spread = seed_spread(runs)
    assert spread[True] == pytest.approx((0.05, 0.2))
    assert spread[False] == pytest.approx((0.20, 1.5))
    with pytest.raises(ValueError, match="at least two runs, got 1"):
        seed_spread(runs[:1])


def test_select_refuses_runs_that_are_not_candidates_before_scoring(capsys, tmp_path):
    other = str(tmp_path / "other.safetensors")
    weights = str(DEFAULT_WEIGHTS)
    assert main(["select", weights, weights, "--runs", weights, other]) == 2
    assert f"--runs takes two or more of the candidates; not a candidate: {other}" in (
        capsys.readouterr().err
    )
    assert main(["select", weights, weights, "--runs", weights]) == 2
    assert "got one" in capsys.readouterr().err


def test_held_out_splits_open_for_eval():
    pairs = list(open_pairs("synthetic:large_disparity", synthetic_count=2))
    assert len(pairs) == 2 and all(p["disparity"].max() > 0.22 * 384 for p in pairs)
    with pytest.raises(ValueError, match="unknown hard split"):
        list(open_pairs("synthetic:nope"))


def test_select_refuses_the_default_against_itself(capsys, tmp_path):
    weights, report = str(DEFAULT_WEIGHTS), tmp_path / "select.json"
    runs = ["--runs", weights, weights, "--json", str(report)]
    code = main(["select", weights, weights, "--count", "1", *runs])
    out = capsys.readouterr().out
    assert code == 1
    assert "| synthetic:thin | 1 |" in out
    assert "fails: not better on motorcycle at scale default" in out
    # the same file against itself: no difference, and an interval of none
    assert "Motorcycle at the default scale: EPE +0.000 px (95 % interval +0.000 to +0.000)" in out
    assert "Motorcycle at scale 1: EPE +0.000 px" in out
    assert np.isfinite(float(out.split("| motorcycle | 0.5 | ")[1].split(" / ")[0]))
    # a file named twice as runs of one recipe: a spread of nothing, printed and kept
    name = DEFAULT_WEIGHTS.name
    assert f"Seed spread of {name}, {name} on Motorcycle at the default scale: EPE 0.000 px" in out
    spread = json.loads(report.read_text())["seed_spread"]
    assert spread["runs"] == [weights, weights] and spread["1.0"] == {"epe": 0.0, "bad3": 0.0}
