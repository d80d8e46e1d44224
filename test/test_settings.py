# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo settings`` and ``with_settings`` (model/weights.py): run-time settings rewritten,
tensors and metadata kept."""

import pytest
import torch
from model_fixtures import REFINED, tiny_model, with_random_outputs

from edgestereo_ros.model import load_weights, save_weights
from edgestereo_ros.model.weights import read_config, with_settings
from edgestereo_ros.tools.cli import main


@pytest.fixture
def weights(tmp_path):
    model = with_random_outputs(tiny_model(**REFINED))
    return save_weights(model, tmp_path / "in.safetensors", {"phase": 4})


def test_the_cli_writes_the_settings_and_keeps_tensors_and_metadata(weights, tmp_path, capsys):
    out = tmp_path / "out.safetensors"
    assert main(["settings", str(weights), str(out), "--step-median", "6"]) == 0
    assert "step_median 6" in capsys.readouterr().out
    config, meta = read_config(out)
    assert config.step_median == 6 and meta["phase"] == "4"
    assert meta["settings"] == "step_median 6"
    before, after = load_weights(weights)[0].state_dict(), load_weights(out)[0].state_dict()
    assert all(torch.equal(before[name], after[name]) for name in before)
    assert config.replace(step_median=0) == read_config(weights)[0]


def test_both_settings_at_once(weights, tmp_path):
    out = with_settings(weights, tmp_path / "o.safetensors", step_median=4, inference_scale=0.75)
    config, meta = read_config(out)
    assert (config.step_median, config.inference_scale) == (4, 0.75)
    assert meta["settings"] == "inference_scale 0.75, step_median 4"


def test_bad_settings_are_refused_with_the_reason(weights, tmp_path, capsys):
    out = tmp_path / "o.safetensors"
    assert main(["settings", str(weights), str(out)]) == 2
    assert "give --step-median or --inference-scale" in capsys.readouterr().err
    assert main(["settings", str(weights), str(out), "--inference-scale", "2"]) == 2
    assert "inference_scale must lie in [0.1, 1.0]" in capsys.readouterr().err
    assert main(["settings", str(tmp_path / "none.safetensors"), str(out), "--step-median", "8"])
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(ValueError, match="expected some of the settings"):
        with_settings(weights, out, decoder=(8,))
    assert not out.exists()
