# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo average``: the mean of weights files of one network, through
the real CLI and files."""

from __future__ import annotations

import re

import torch
from model_fixtures import HALF, tiny_model

from edgestereo_ros.model import load_weights, save_weights
from edgestereo_ros.tools.cli import main


def _saved(tmp_path, name, seed, **overrides):
    torch.manual_seed(seed)
    model = tiny_model(**overrides)
    for parameter in model.parameters():  # the zero-initialised output layers too
        parameter.data.normal_()
    return save_weights(
        model,
        tmp_path / name,
        {"phase": "5", "dataset": "synthetic", "iterations": str(100 * seed)},
    )


def test_average_writes_the_tensor_mean_and_the_shared_metadata(tmp_path):
    paths = [_saved(tmp_path, f"run{seed}.safetensors", seed) for seed in (1, 2, 3)]
    assert main(["average", str(tmp_path / "soup.safetensors"), *map(str, paths)]) == 0
    soup, meta = load_weights(tmp_path / "soup.safetensors")
    states = [load_weights(path)[0].state_dict() for path in paths]
    for name, tensor in soup.state_dict().items():
        assert torch.allclose(
            tensor, (states[0][name] + states[1][name] + states[2][name]) / 3, atol=1e-6
        ), name
    # the runs disagree on it
    assert meta["phase"] == "5" and meta["dataset"] == "synthetic" and "iterations" not in meta
    assert meta["averaged"] == "run1.safetensors, run2.safetensors, run3.safetensors"
    assert soup.config == load_weights(paths[0])[0].config


def test_average_refuses_other_networks_and_a_single_file(tmp_path, capsys):
    lite, half = _saved(tmp_path, "a.safetensors", 1), _saved(tmp_path, "b.safetensors", 2, **HALF)
    assert main(["average", str(tmp_path / "soup.safetensors"), str(lite), str(half)]) == 2
    assert re.search(
        r"edgestereo average: error: .*b.safetensors holds another network than .*a.safetensors "
        r"\(differs in .*decoder",
        capsys.readouterr().err,
    )
    assert main(["average", str(tmp_path / "soup.safetensors"), str(lite)]) == 2
    assert "at least two weights files, got 1" in capsys.readouterr().err
    assert (
        main(
            [
                "average",
                str(tmp_path / "soup.safetensors"),
                str(lite),
                str(tmp_path / "missing.safetensors"),
            ]
        )
        == 2
    )
    assert "missing.safetensors does not exist" in capsys.readouterr().err
    assert not (tmp_path / "soup.safetensors").exists()
