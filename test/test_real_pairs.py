# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Phase 5 with a camera's unlabeled pairs in the loop (``--real-pair``): their steps follow the
synthetic ones as asked, they teach the network the pairs, and the weights say so."""

import csv

import cv2
import numpy as np
import pytest
import torch
from model_fixtures import train_tiny_phase

from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.model import StereoPredictor, load_weights
from edgestereo_ros.training.adapt import read_pairs
from edgestereo_ros.training.adaptation import pair_scores, prepare_pairs
from edgestereo_ros.training.real_pairs import RealPairSteps
from edgestereo_ros.training.train import TrainOptions, set_trainable, train_phase

SCENE = SceneSettings(height=128, width=192, max_disparity=(8.0, 20.0), photometric=False)
RANGE = dict(real_num_disparities=32)  # a random network's output spans no range to label


def _grey_pairs(tmp_path, count):
    """Synthetic scenes written as grey PNG files, as a mono camera's pairs come."""
    paths = []
    for i in range(count):
        scene = render_scene(21, i, SCENE)
        pair = []
        for view in ("left", "right"):
            path = tmp_path / f"{i}_{view}.png"
            cv2.imwrite(str(path), scene[view].mean(axis=2).astype(np.uint8))
            pair.append(path)
        paths.append(tuple(pair))
    return tuple(paths)


def test_a_real_pair_step_follows_every_nth_synthetic_step_and_the_weights_say_so(tmp_path):
    pairs = _grey_pairs(tmp_path, 2)
    _, weights = train_tiny_phase(tmp_path, 5, 4, real_pairs=pairs, real_every=2, **RANGE)
    with open(tmp_path / "run" / "phase5_log.csv") as f:
        rows = list(csv.DictReader(f))
    assert [bool(row["real_loss"]) for row in rows] == [False, True, False, True]
    assert all(float(row["real_loss"]) > 0 for row in rows[1::2])
    _, meta = load_weights(weights)
    assert meta["real_pairs"] == "0_left, 1_left" and meta["real_every"] == "2"
    assert meta["real_trains"] == "all"


def _phase_5(init, out, **options):
    return train_phase(
        TrainOptions(
            phase=5,
            out=out,
            init=init,
            iterations=20,
            batch_size=1,
            crop=(128, 128),
            lr=2e-3,
            seed=3,
            workers=0,
            eval_every=0,
            **options,
        )
    )


def test_real_pair_steps_teach_the_network_the_pairs(tmp_path):
    pairs = _grey_pairs(tmp_path, 2)
    _, trained = train_tiny_phase(tmp_path / "start", 5, 40, lr=2e-3)  # a network that matches
    plain = _phase_5(trained, tmp_path / "plain")
    joint = _phase_5(trained, tmp_path / "joint", real_pairs=pairs, **RANGE)
    model, _ = load_weights(trained)
    prepared, _ = prepare_pairs(model, read_pairs(list(pairs), None), num_disparities=32)

    def agreement(path):
        predictor = StereoPredictor.from_pretrained(path)
        disparities = [predictor.predict(p.pair.left, p.pair.right)[0] for p in prepared]
        return pair_scores(prepared, disparities)["sgbm_epe"]

    assert agreement(joint) < 0.8 * agreement(plain)


def test_real_pairs_outside_phase_5_are_refused(tmp_path):
    pairs = _grey_pairs(tmp_path, 1)
    with pytest.raises(ValueError, match="--real-pair with --phase 4 --real-every 1"):
        train_tiny_phase(tmp_path, 4, 1, real_pairs=pairs)


def test_camera_refinement_real_steps_leave_the_rest_of_the_network_as_it_was(tmp_path):
    pairs = _grey_pairs(tmp_path, 2)
    _, trained = train_tiny_phase(tmp_path / "start", 5, 4, lr=2e-3)
    model, _ = load_weights(trained)
    steps = RealPairSteps.prepare(model, pairs, 1, 3, 32, trains="camera-refinement")
    params = set_trainable(model, 5, False)
    optimizer = torch.optim.Adam(params, lr=1e-2)
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    with steps.training(model) as trained_params:
        optimizer.zero_grad(set_to_none=True)
        steps.loss(model).backward()
        optimizer.step()
    assert len(trained_params) < len(params)
    assert all(p.requires_grad for p in params)  # the flags are back
    moved = {n for n, p in model.named_parameters() if not torch.equal(p, before[n])}
    assert moved and all(n.startswith(("camera_refinement.", "convex_upsampling.")) for n in moved)


def test_real_trains_without_real_pairs_is_refused(tmp_path):
    with pytest.raises(ValueError, match="--real-trains camera-refinement without --real-pair"):
        train_tiny_phase(tmp_path, 5, 1, real_trains="camera-refinement")
