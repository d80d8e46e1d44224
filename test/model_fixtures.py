# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Tiny network configs shared by the model tests."""

from edgestereo_ros.model import build_model

TINY = dict(
    backbone=(4, 4, 4, 4, 4),
    reduced_width=4,
    mixed_width=8,
    context_width=2,
    # like lite: the pyramid stops at 1/4
    encoder=(8, 8, 8, 8, 8),
    decoder=(8, 8, 8, 8, 8),
    edge_side_width=2,
    camera_refinement=(),
)


# the paper's pyramid, up to full size
FULL_SIZE = dict(decoder=(8, 8, 8, 8, 8, 4, 4), finest_scale=1)
# stage Q's: to 1/2, a local cost there
HALF = dict(decoder=(8, 8, 8, 8, 8, 4), finest_scale=2, local_cost_scales=(8, 4, 2))


def tiny_model(**overrides):
    return build_model("lite", **{**TINY, **overrides})


# like lite: a camera refinement at 1/4 and 1/2 of the camera
REFINED = dict(camera_refinement=(4, 4, 4, 4))


def with_random_outputs(model, seed=0):
    """Give the zero-initialised output convs random weights, so every scale adds a residual."""
    import torch

    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, module in model.named_modules():
            if name.endswith(".out"):
                module.weight.copy_(torch.randn(module.weight.shape, generator=generator) * 0.05)
                module.bias.fill_(0.5)
    return model


def train_steps(model, params, phase, crop, lr, steps=25, **weights):
    """``steps`` Adam steps of ``phase_loss`` on one batch of two synthetic scenes; the losses
    and the last prediction."""
    import torch

    from edgestereo_ros.training.data import synthetic_pairs
    from edgestereo_ros.training.train import phase_loss

    optimizer = torch.optim.Adam(params, lr=lr)
    data = synthetic_pairs(5, crop)
    batch = {
        k: torch.stack([data[i][k] for i in range(2)])
        for k in ("left", "right", "disparity", "edge")
    }
    losses = []
    for _ in range(steps):
        loss, pred = phase_loss(model, model, batch, phase, smoothness_weight=0.0, **weights)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert pred.shape[-2:] == crop
    return losses


def train_tiny_phase(tmp_path, phase, iterations, **options):
    """A tiny ``REFINED`` network with random outputs saved, then ``train_phase`` from it on
    128x128 crops, as the CLI runs it; the base's path and the weights written."""
    from edgestereo_ros.model import save_weights
    from edgestereo_ros.training.train import TrainOptions, train_phase

    base = save_weights(with_random_outputs(tiny_model(**REFINED)), tmp_path / "base.safetensors")
    options = TrainOptions(
        phase=phase,
        out=tmp_path / "run",
        init=base,
        iterations=iterations,
        batch_size=1,
        crop=(128, 128),
        workers=0,
        eval_every=0,
        **options,
    )
    return base, train_phase(options)


def motorcycle_quarter(even_sides=False):
    """Motorcycle's views shrunk to 1/4 (to even sides if asked: whole 1/2 cells): real pixels,
    small enough for tiny networks."""
    from edgestereo_ros.data.loaders import motorcycle

    scene = motorcycle()
    rows, cols = (496, 736) if even_sides else scene["left"].shape[:2]
    return tuple(scene[view][:rows:4, :cols:4].copy() for view in ("left", "right"))


def run_recipe(script, tmp_path, crop=(128, 128), env=None, weights="phase4.safetensors", args=()):
    """A scripts/ recipe of the camera phases at two iterations, from a tiny refined base with a
    convex upsampling, on a photo directory of two of scikit-image's photographs, with ``env``
    added to the environment and ``args`` to the training flags; the weights it wrote to
    ``run/<weights>`` and their metadata."""
    import os
    import subprocess
    import sys

    import cv2
    from skimage import data

    from edgestereo_ros.model import load_weights, save_weights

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
    env = {**os.environ, "PYTHON": sys.executable, "THREADS": "1", "BASE": str(base), **(env or {})}
    result = subprocess.run(
        ["bash", str(script), str(tmp_path / "run"), str(photos), "--iterations", "2"]
        + ["--crop", *map(str, crop), "--batch-size", "1", "--workers", "0", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return load_weights(tmp_path / "run" / weights)


def assert_rerun_skips(script, tmp_path, env, finished, expect):
    """Run a scripts/ recipe again on ``tmp_path/run``: it succeeds, prints ``expect`` and
    leaves the ``finished`` weights files as they were (a finished step is skipped)."""
    import os
    import subprocess
    import sys

    stamps = [path.stat().st_mtime_ns for path in finished]
    again = subprocess.run(
        ["bash", str(script), str(tmp_path / "run"), str(tmp_path / "photos")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **env, "PYTHON": sys.executable},
    )
    assert again.returncode == 0 and expect in again.stdout, again.stderr[-2000:]
    assert [path.stat().st_mtime_ns for path in finished] == stamps
