# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo eval`` and evaluate_pairs: plumbing on tiny random weights
(accuracy not asserted)."""

import json

import numpy as np
import pytest
import torch
from model_fixtures import REFINED, tiny_model, with_random_outputs

from edgestereo_ros.evaluation.evaluate import evaluate_pairs
from edgestereo_ros.model import build_model, save_weights
from edgestereo_ros.tools.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return save_weights(build_model("lite"), tmp_path_factory.mktemp("w") / "w.safetensors")


def _pairs(n=2):
    rng = np.random.default_rng(0)
    for i in range(n):
        texture = rng.integers(0, 256, (32, 80, 3), dtype=np.uint8)
        gt = np.full((32, 64), 5.0, np.float32)
        gt[0] = 0.0  # invalid row
        yield {"left": texture[:, :64], "right": texture[:, 5:69], "disparity": gt, "name": f"p{i}"}


def test_evaluate_pairs_scores_both_methods_on_the_same_pairs():
    table = evaluate_pairs(
        lambda left, right: (np.full(left.shape[:2], 6.0, np.float32), None),
        _pairs(),
        method="const",
    )
    assert [row.method for row in table.rows] == ["const", "StereoSGBM_3WAY"]
    const = table.rows[0]
    assert const.pairs == 2 and const.metrics.valid_pixels == 2 * 31 * 64
    assert const.metrics.epe == pytest.approx(1.0) and const.metrics.bad1 == 0.0
    assert {(p["name"], p["method"]) for p in table.per_pair} == {
        (n, m) for n in ("p0", "p1") for m in ("const", "StereoSGBM_3WAY")
    }
    text = table.markdown()
    assert "| const | 1.000 | 0.00 |" in text and "| StereoSGBM_3WAY |" in text
    assert json.dumps(table.as_dict())


def test_evaluate_pairs_errors():
    with pytest.raises(ValueError, match="method 'bad' returned disparity of shape \\(2, 2\\)"):
        evaluate_pairs(lambda left, right: np.zeros((2, 2)), _pairs(1), method="bad", sgbm=False)
    no_gt = [
        {
            "left": np.zeros((8, 8, 3), np.uint8),
            "right": np.zeros((8, 8, 3), np.uint8),
            "disparity": None,
            "name": "x",
        }
    ]
    with pytest.raises(ValueError, match="pair x has no ground-truth"):
        evaluate_pairs(lambda left, right: left[..., 0], no_gt)


def test_cli_on_motorcycle(weights, tmp_path, capsys):
    out = tmp_path / "eval.json"
    rc = main(
        [
            "eval",
            "--weights",
            str(weights),
            "--dataset",
            "motorcycle",
            "--inference-scale",
            "0.25",
            "--threads",
            "1",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "### motorcycle (1 pair, " in text
    assert "| EdgeStereo lite |" in text and "| StereoSGBM_3WAY |" in text
    assert (
        "| Method | EPE (px) | bad-1 (%) | bad-2 (%) | bad-3 (%) | D1 (%) | time (ms/pair) |"
        in text
    )
    report = json.loads(out.read_text())
    assert [m["method"] for m in report["tables"][0]["methods"]] == [
        "EdgeStereo lite",
        "StereoSGBM_3WAY",
    ]


def test_cli_on_synthetic(weights, capsys):
    pytest.importorskip(
        "edgestereo_ros.data.synthetic",
        reason="the synthetic generator (edgestereo_ros.data.synthetic) is not available",
    )
    rc = main(
        [
            "eval",
            "--weights",
            str(weights),
            "--dataset",
            "synthetic",
            "--synthetic-count",
            "2",
            "--synthetic-size",
            "64",
            "128",
            "--threads",
            "1",
        ]
    )
    assert rc == 0
    assert "### synthetic (2 pairs, " in capsys.readouterr().out


def test_cli_errors(weights, tmp_path, capsys):
    assert main(["eval", "--weights", str(weights), "--dataset", f"kitti2015:{tmp_path}"]) == 2
    assert "Kitti2015: no stereo pairs found under" in capsys.readouterr().err
    assert main(["eval", "--weights", str(weights), "--dataset", f"bsds500:{tmp_path}"]) == 2
    assert "BSDS500 has no disparity" in capsys.readouterr().err
    assert (
        main(
            ["eval", "--weights", str(tmp_path / "missing.safetensors"), "--dataset", "motorcycle"]
        )
        == 2
    )
    assert "missing.safetensors does not exist" in capsys.readouterr().err


def test_cli_can_skip_the_camera_refinement(tmp_path, capsys):
    weights = save_weights(
        with_random_outputs(tiny_model(**REFINED)), tmp_path / "refined.safetensors"
    )
    epe = {}
    for off in (False, True):
        out = tmp_path / f"eval_{off}.json"
        args = [
            "eval",
            "--weights",
            str(weights),
            "--dataset",
            "synthetic",
            "--synthetic-count",
            "2",
            "--synthetic-size",
            "64",
            "128",
            "--threads",
            "1",
            "--json",
            str(out),
        ]
        assert main(args + (["--no-camera-refinement"] if off else [])) == 0
        assert ("camera refinement off" in capsys.readouterr().out) is off
        report = json.loads(out.read_text())
        assert report["camera_refinement"] is not off
        epe[off] = report["tables"][0]["methods"][0]["epe"]
    assert epe[False] != epe[True]
