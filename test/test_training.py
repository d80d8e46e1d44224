# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Training: loss goes down, checkpoints resume, phases freeze the right layers, DDP runs."""

import argparse
import csv
import os
import shutil
import subprocess
import sys

import pytest
import torch
from model_fixtures import HALF, tiny_model

from edgestereo_ros.data.synthetic import SceneSettings
from edgestereo_ros.model import load_weights, save_weights
from edgestereo_ros.training import train as train_module
from edgestereo_ros.training.data import synthetic_pairs
from edgestereo_ros.training.schedules import RECIPES, learning_rate
from edgestereo_ros.training.train import phase_loss, set_trainable

torch.set_num_threads(1)


def make_options(tmp_path, init, phase=2, iterations=6, resume=False, extra=()):
    parser = argparse.ArgumentParser()
    train_module.add_arguments(parser)
    argv = [
        "--phase",
        str(phase),
        "--init",
        str(init),
        "--out",
        str(tmp_path / "run"),
        "--iterations",
        str(iterations),
        "--batch-size",
        "2",
        "--crop",
        "64",
        "128",
        "--workers",
        "0",
        "--checkpoint-every",
        "3",
        "--eval-every",
        "3",
        *extra,
    ]
    if resume:
        argv.append("--resume")
    return train_module.train_options(parser.parse_args(argv))


def batch_of(count, crop=(64, 128)):
    data = synthetic_pairs(11, crop)
    samples = [data[i] for i in range(count)]
    return {k: torch.stack([s[k] for s in samples]) for k in samples[0]}


@pytest.mark.parametrize("phase,lr", [(1, 2e-2), (2, 2e-3), (3, 2e-3)])
def test_a_few_steps_lower_the_loss(phase, lr):
    torch.manual_seed(0)
    model = tiny_model().train()
    params = set_trainable(model, phase, freeze_backbone=False)
    optimizer = torch.optim.Adam(params, lr=lr)
    batch = batch_of(2)
    losses = []
    for _ in range(25):
        loss, _ = phase_loss(model, model, batch, phase, smoothness_weight=0.1)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert sum(losses[-3:]) / 3 < 0.9 * sum(losses[:3]) / 3


def test_phases_freeze_what_the_paper_freezes():
    model = tiny_model()
    set_trainable(model, 1, freeze_backbone=False)
    assert all(
        p.requires_grad == n.startswith(("backbone.", "edge_branch."))
        for n, p in model.named_parameters()
    )
    set_trainable(model, 2, freeze_backbone=False)
    assert all(
        p.requires_grad == (not n.startswith("edge_branch.")) for n, p in model.named_parameters()
    )
    set_trainable(model, 3, freeze_backbone=True)
    assert all(
        p.requires_grad == (not n.startswith("backbone.")) for n, p in model.named_parameters()
    )


def test_schedules():
    paper = RECIPES["paper"][3]
    assert learning_rate(paper, 0, paper.iterations, 1e-4) == pytest.approx(1e-4)
    assert learning_rate(paper, 300_000, paper.iterations, 1e-4) == pytest.approx(5e-5)
    assert learning_rate(paper, 599_999, paper.iterations, 1e-4) == pytest.approx(2.5e-5)
    lite = RECIPES["lite"][2]
    assert learning_rate(lite, 0, 1000, 1e-3) < 1e-3  # warm-up
    assert learning_rate(lite, 999, 1000, 1e-3) == pytest.approx(
        1e-3 * lite.final_lr_fraction, rel=0.05
    )
    assert (
        RECIPES["lite"][2].smoothness_weight == 0.1 and RECIPES["lite"][3].smoothness_weight == 0.0
    )


def test_cli_run_writes_log_checkpoint_weights_and_resumes(tmp_path):
    init = save_weights(tiny_model(), tmp_path / "init.safetensors")
    weights = train_module.train_phase(make_options(tmp_path, init, iterations=6))
    model, meta = load_weights(weights)
    assert meta["iterations"] == "6" and meta["phase"] == "2"
    with open(tmp_path / "run" / "phase2_log.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == list(range(1, 7))
    assert rows[2]["eval_epe"] and float(rows[-1]["train_epe"]) > 0
    # rows a killed run wrote after its checkpoint
    with open(tmp_path / "run" / "phase2_log.csv", "a", newline="") as f:
        csv.writer(f).writerows([[7, 2, 1.0, 1.0, 1e-3, 0.1, ""], [8, 2, 1.0, 1.0, 1e-3, 0.1, ""]])
    train_module.train_phase(make_options(tmp_path, init, iterations=9, resume=True))
    with open(tmp_path / "run" / "phase2_log.csv") as f:
        steps = [int(r["step"]) for r in csv.DictReader(f)]
    assert steps == list(range(1, 10))  # continued from step 6, not restarted, no duplicate rows
    state = torch.load(tmp_path / "run" / "phase2_last.pt", weights_only=True)
    assert state["step"] == 9


def test_max_disparity_reaches_the_loader_and_a_reversed_range_is_refused(tmp_path):
    init = save_weights(tiny_model(), tmp_path / "init.safetensors")
    extra = ("--max-disparity", "40", "48", "--range-prior", "log-uniform")
    options = make_options(tmp_path, init, extra=extra)
    assert options.max_disparity == (40.0, 48.0)
    settings = train_module._loader(options, batch_size=2, rank=0, start=0).dataset.dataset.settings
    assert (settings.max_disparity, settings.range_prior) == ((40.0, 48.0), "log-uniform")
    _, meta = load_weights(train_module.train_phase(options))
    # the weights say what they were trained on
    assert (meta["max_disparity"], meta["range_prior"]) == ("40 48", "log-uniform")
    with pytest.raises(ValueError, match="--max-disparity 48 40"):
        train_module.train_phase(
            make_options(tmp_path, init, extra=("--max-disparity", "48", "40"))
        )


def test_range_scope_v2_sets_data_v2_alone_and_needs_the_mix(tmp_path):
    init = save_weights(tiny_model(), tmp_path / "init.safetensors")
    wide = ("--max-disparity", "40", "48", "--range-prior", "log-uniform", "--range-scope", "v2")
    options = make_options(tmp_path, init, extra=("--dataset", "synthetic-mix", *wide))
    original, v2 = train_module._loader(options, batch_size=2, rank=0, start=0).dataset.datasets
    assert original.dataset.settings.max_disparity == SceneSettings().max_disparity
    assert original.dataset.settings.range_prior == "uniform"
    assert (v2.dataset.settings.max_disparity, v2.dataset.settings.range_prior) == (
        (40.0, 48.0),
        "log-uniform",
    )
    with pytest.raises(ValueError, match="--range-scope v2 with --dataset synthetic:"):
        train_module.train_phase(make_options(tmp_path, init, extra=wide))


def test_resume_without_checkpoint_is_a_clear_error(tmp_path):
    init = save_weights(tiny_model(), tmp_path / "init.safetensors")
    with pytest.raises(FileNotFoundError, match="phase2_last.pt"):
        train_module.train_phase(make_options(tmp_path, init, resume=True))


def test_backbone_weights_of_wrong_width_are_refused(tmp_path):
    state = {f"features.{i}.weight": torch.zeros(64, 3, 3, 3) for i in (0,)}
    state["features.0.bias"] = torch.zeros(64)
    torch.save(state, tmp_path / "vgg16.pth")
    with pytest.raises(ValueError, match="vgg16.pth.*features.0.weight"):
        train_module.load_vgg16_backbone(tiny_model(), tmp_path / "vgg16.pth")


@pytest.mark.skipif(
    shutil.which("torchrun", path=os.path.dirname(sys.executable)) is None,
    reason="torchrun not installed",
)
def test_torchrun_two_cpu_processes_with_gloo(tmp_path):
    init = save_weights(tiny_model(), tmp_path / "init.safetensors")
    torchrun = os.path.join(os.path.dirname(sys.executable), "torchrun")
    cmd = [
        torchrun,
        "--standalone",
        "--nproc_per_node",
        "2",
        "-m",
        "edgestereo_ros.tools.cli",
        "train",
        "--phase",
        "3",
        "--init",
        str(init),
        "--out",
        str(tmp_path / "ddp"),
        "--iterations",
        "3",
        "--batch-size",
        "1",
        "--crop",
        "64",
        "64",
        "--workers",
        "0",
        "--threads",
        "1",
        "--device",
        "cpu",
        "--eval-every",
        "0",
    ]
    result = subprocess.run(
        cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"}
    )
    assert result.returncode == 0, result.stderr[-3000:]
    model, meta = load_weights(tmp_path / "ddp" / "phase3.safetensors")
    assert meta["iterations"] == "3"


def test_warm_start_from_a_half_pyramid_drops_its_half_block_and_keeps_every_other_tensor(
    tmp_path,
):
    """Stage R's start: Q's network (to 1/2, a local cost there) into lite's (to 1/4)."""
    torch.manual_seed(0)
    source = save_weights(tiny_model(**HALF), tmp_path / "half.safetensors")
    quarter = tiny_model()
    assert train_module.warm_start(quarter, source) == []
    kept = load_weights(source)[0].state_dict()
    assert sorted(set(kept) - set(quarter.state_dict())) == sorted(
        n for n in kept if n.startswith("residual_pyramid.blocks.5.")
    )
    for name, tensor in quarter.state_dict().items():
        torch.testing.assert_close(tensor, kept[name])


def test_warm_start_copies_matching_tensors_and_keeps_the_rest(tmp_path):
    torch.manual_seed(0)
    source = save_weights(tiny_model(), tmp_path / "narrow.safetensors")
    wider = tiny_model(decoder=(8, 8, 8, 8, 16))
    before = {k: v.clone() for k, v in wider.state_dict().items()}
    fresh = train_module.warm_start(wider, source)
    assert fresh and all(name.startswith("residual_pyramid.blocks.4.body") for name in fresh)
    narrow = load_weights(source)[0].state_dict()
    for name, tensor in wider.state_dict().items():
        if name in fresh:
            torch.testing.assert_close(tensor, before[name])
        elif tensor.shape != narrow[name].shape:  # the output conv of the wider block gained inputs
            torch.testing.assert_close(tensor[:, : narrow[name].shape[1]], narrow[name])
            assert torch.all(tensor[:, narrow[name].shape[1] :] == 0)
        else:
            torch.testing.assert_close(tensor, narrow[name])


def test_warm_start_into_a_new_local_cost_keeps_the_source_prediction(tmp_path):
    torch.manual_seed(0)
    plain = tiny_model(local_cost_radius=0)
    for block in plain.residual_pyramid.blocks:  # trained-looking residuals, not the zero init
        torch.nn.init.normal_(block.out.weight, std=0.05)
    source = save_weights(plain, tmp_path / "plain.safetensors")
    matching = tiny_model(local_cost_radius=3)
    assert train_module.warm_start(matching, source) == []
    batch = batch_of(1)
    with torch.no_grad():
        expected = plain.eval()(batch["left"], batch["right"]).disparity
        got = matching.eval()(batch["left"], batch["right"]).disparity
    torch.testing.assert_close(got, expected)
    first = matching.residual_pyramid.blocks[4].body[0][0].weight
    assert first.shape[1] == plain.residual_pyramid.blocks[4].body[0][0].weight.shape[1] + 7
    assert torch.all(first[:, -7:] == 0)


def test_phase_3_keeps_an_edge_loss_when_asked():
    torch.manual_seed(0)
    model = tiny_model().train()
    set_trainable(model, 3, freeze_backbone=False)
    batch = batch_of(2)
    plain, _ = phase_loss(model, model, batch, 3, smoothness_weight=0.0)
    with_edge, _ = phase_loss(model, model, batch, 3, smoothness_weight=0.0, edge_weight=0.5)
    assert with_edge > plain
    with_edge.backward()
    assert model.edge_branch.fuse.weight.grad.abs().sum() > 0
    assert RECIPES["lite"][3].edge_weight > 0 and RECIPES["paper"][3].edge_weight == 0
