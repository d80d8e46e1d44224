# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo adapt``: its losses on hand-made and synthetic pairs, its SGBM proxy labels, and
a short run on a tiny synthetic bag whose weights the live node then loads."""

import json

import cv2
import numpy as np
import pytest
import torch
from conftest import image_msg
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from edgestereo_ros.data.synthetic import SceneSettings, render_scene
from edgestereo_ros.evaluation.confident_sgbm import (
    confident_sgbm,
    left_right_consistent,
    right_view_disparity,
    textured,
)
from edgestereo_ros.evaluation.sgbm import SGBM
from edgestereo_ros.model import StereoPredictor, load_weights
from edgestereo_ros.tools.cli import main
from edgestereo_ros.training.self_supervision import (
    occluded,
    out_of_view,
    photometric_loss,
    robust_loss,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LEFT, RIGHT = "/cam/left/image_rect", "/cam/right/image_rect"
SCENE = SceneSettings(height=128, width=192, max_disparity=(8.0, 20.0), photometric=False)


def _tensor(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0


def _disp(values: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(values, np.float32))[None, None]


def test_left_right_check_on_a_hand_made_case():
    left = np.full((2, 8), 2.0, np.float32)
    right = np.full((2, 8), 2.0, np.float32)
    right[0, 3] = 5.0  # what left x = 5 (d = 2) sees disagrees by 3 px
    left[1, 6] = np.nan  # SGBM gave no value
    consistent = left_right_consistent(left, right)
    expected = np.ones((2, 8), bool)
    expected[:, :2] = False  # x - d < 0: outside the right view
    expected[0, 5] = False
    expected[1, 6] = False
    np.testing.assert_array_equal(consistent, expected)
    assert left_right_consistent(left, right + 0.9)[0, 4]  # within 1 px passes


def test_blank_blocks_are_not_textured():
    rng = np.random.default_rng(2)
    image = np.full((20, 40, 3), 200, np.uint8)
    image[:, 20:] = rng.integers(0, 256, (20, 20, 3), dtype=np.uint8)
    texture = textured(image)
    assert not texture[:, :17].any() and texture[:, 21:].all()


def test_right_view_disparity_matches_from_the_right():
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (64, 160 + 6, 3), dtype=np.uint8)
    left, right = (
        np.ascontiguousarray(texture[:, :160]),
        np.ascontiguousarray(texture[:, 6:]),
    )  # d = 6
    disp = right_view_disparity(SGBM(16, fill=False), left, right)
    inner = disp[8:-8, 8:-24]  # the right view's last 6 columns have no left match
    assert np.nanmedian(inner) == pytest.approx(6.0, abs=0.1)


def test_proxy_labels_are_confident_pixels_of_a_synthetic_scene():
    scene = render_scene(3, 0, SCENE)
    labels = confident_sgbm(scene["left"], scene["right"], 32)
    kept = np.isfinite(labels)
    assert 0.4 < kept.mean() < 1.0
    assert not kept[:, :8].any()  # SGBM has no match left of its range
    error = np.abs(labels[kept] - scene["disparity"][kept])
    assert np.mean(error < 1.0) > 0.9
    raw = SGBM(32, fill=False)(scene["left"], scene["right"])
    raw_error = np.abs(raw - scene["disparity"])[np.isfinite(raw)]
    assert np.mean(raw_error > 3.0) > np.mean(error > 3.0)  # the left-right check drops outliers


def test_photometric_loss_is_zero_at_the_true_disparity():
    rng = np.random.default_rng(1)
    texture = rng.integers(0, 256, (48, 96 + 3, 3), dtype=np.uint8)
    left, right = (
        _tensor(np.ascontiguousarray(texture[:, :96])),
        _tensor(np.ascontiguousarray(texture[:, 3:])),
    )
    truth = torch.full((1, 1, 48, 96), 3.0)
    assert float(photometric_loss(left, right, truth)) < 1e-6
    assert float(photometric_loss(left, right, truth + 2.0)) > 0.1


def test_photometric_loss_ranks_the_true_disparity_of_a_synthetic_scene_first():
    scene = render_scene(5, 1, SCENE)
    left, right, gt = _tensor(scene["left"]), _tensor(scene["right"]), _disp(scene["disparity"])
    true_loss = float(photometric_loss(left, right, gt))
    for wrong in (gt + 2.0, gt * 0.8, torch.full_like(gt, float(gt.mean()))):
        assert float(photometric_loss(left, right, wrong)) > 2 * true_loss


def test_occlusion_and_out_of_view_masks():
    disp = np.full((1, 20), 2.0, np.float32)
    disp[0, 10:] = 6.0  # a foreground step: x >= 10 lands at x - 6 >= 4
    hidden = occluded(_disp(disp))[0, 0, 0].numpy()
    expected = np.zeros(20, bool)
    expected[6:10] = True  # background pixels landing on 4..7, where the foreground is seen
    np.testing.assert_array_equal(hidden, expected)
    np.testing.assert_array_equal(
        out_of_view(_disp(disp))[0, 0, 0].numpy()[:3], [True, True, False]
    )


def test_robust_loss_is_linear_for_outliers_and_ignores_unlabelled_pixels():
    pred = torch.zeros(1, 1, 1, 3, requires_grad=True)
    target = torch.tensor([[[[0.5, 10.0, float("nan")]]]])
    loss = robust_loss(pred, target, torch.isfinite(target))
    loss.backward()
    assert float(loss.detach()) == pytest.approx((0.5 * 0.5**2 + 9.5) / 3)
    np.testing.assert_allclose(pred.grad.flatten().numpy(), [-0.5 / 3, -1 / 3, 0.0], rtol=1e-6)


def _write_bag(path, scenes: list[dict]) -> None:
    """Mono8 image pairs, as a mono camera records them, one every 100 ms."""
    with Writer(path, version=9) as writer:
        topics = {
            t: writer.add_connection(t, "sensor_msgs/msg/Image", typestore=TYPESTORE)
            for t in (LEFT, RIGHT)
        }
        for i, scene in enumerate(scenes):
            stamp = 10**9 + i * 10**8
            for topic, view in ((LEFT, "left"), (RIGHT, "right")):
                grey = np.ascontiguousarray(scene[view].mean(axis=2).astype(np.uint8))
                writer.write(
                    topics[topic], stamp, serialize_message(image_msg(grey, "mono8", stamp))
                )


def test_a_short_run_on_a_bag_improves_its_scores_and_the_node_loads_it(
    tmp_path, tiny_weights, make_rig, capsys
):
    scenes = [render_scene(11, i, SCENE) for i in range(4)]
    bag = tmp_path / "bag"
    _write_bag(bag, scenes)
    out = tmp_path / "adapted.safetensors"
    args = [
        str(out),
        "--bag",
        str(bag),
        "--left",
        LEFT,
        "--right",
        RIGHT,
        "--weights",
        str(tiny_weights),
        "--iterations",
        "60",
        "--lr",
        "2e-3",
        "--num-disparities",
        "32",
        "--threads",
        "1",
        "--quiet",
    ]
    assert main(["adapt", *args]) == 0
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["iterations"] == 60 and len(report["adaptation_pairs"]) == 4
    assert main(["adapt", str(tmp_path / "two.safetensors"), *args[1:], "--max-pairs", "2"]) == 0
    every_other = json.loads((tmp_path / "two.json").read_text())["adaptation_pairs"]
    assert every_other == [report["adaptation_pairs"][0], report["adaptation_pairs"][2]]
    assert report["after"]["sgbm_epe"] < 0.8 * report["before"]["sgbm_epe"]
    assert report["after"]["photometric"] < report["before"]["photometric"]
    _, meta = load_weights(out)
    assert meta["adapted_from"] == str(tiny_weights) and meta["adapt_iterations"] == "60"
    assert "photometric" in meta["adapt_losses"] and LEFT in meta["adapt_data"]

    left, right = scenes[0]["left"], scenes[0]["right"]
    rig = make_rig(weights=out)
    rig.send_pair(10**9, left, right)
    assert rig.wait_for(lambda: len(rig.messages("disparity")) == 1)
    image = rig.messages("disparity")[0].image
    published = np.frombuffer(image.data, np.float32).reshape(image.height, image.width)
    adapted, _ = StereoPredictor.from_pretrained(out).predict(left, right)
    base, _ = StereoPredictor.from_pretrained(tiny_weights).predict(left, right)
    np.testing.assert_allclose(published, adapted, atol=1e-4)
    assert np.abs(published - base).mean() > 0.1


def test_holdout_reports_on_the_last_pairs(tmp_path, tiny_weights, capsys):
    paths = []
    for i in range(3):
        scene = render_scene(12, i, SCENE)
        pair = []
        for view in ("left", "right"):
            path = tmp_path / f"{i}_{view}.png"
            cv2.imwrite(str(path), scene[view][..., ::-1])
            pair.append(str(path))
        paths += ["--pair", *pair]
    out = tmp_path / "held.safetensors"
    assert (
        main(
            [
                "adapt",
                str(out),
                *paths,
                "--weights",
                str(tiny_weights),
                "--iterations",
                "2",
                "--holdout",
                "0.3",
                "--num-disparities",
                "32",
                "--threads",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["held_out"] and report["adaptation_pairs"] == ["0_left", "1_left"]
    assert report["report_pairs"] == ["2_left"]
    assert "scored on the 1 held-out pair(s)" in capsys.readouterr().out


def test_bad_input_gets_a_clear_error(tmp_path, tiny_weights, capsys):
    bag = tmp_path / "bag"
    _write_bag(bag, [render_scene(13, 0, SCENE)])
    common = ["--weights", str(tiny_weights), "--iterations", "1", "--quiet"]

    def error_of(*args: str) -> str:
        assert main(["adapt", str(tmp_path / "x.safetensors"), *args, *common]) == 2
        return capsys.readouterr().err

    assert "--left /nope" in error_of("--bag", str(bag), "--left", "/nope", "--right", RIGHT)
    flat = np.full((96, 128, 3), 128, np.uint8)
    for name, image in (("flat.png", flat), ("small.png", flat[:, :100])):
        cv2.imwrite(str(tmp_path / name), image)
    flat_path, small_path = str(tmp_path / "flat.png"), str(tmp_path / "small.png")
    assert "one size" in error_of("--pair", flat_path, small_path)
    assert "confident on 0.0 %" in error_of(
        "--pair", flat_path, flat_path, "--num-disparities", "16"
    )
    assert "exactly one source" in error_of()


def test_adapt_starts_from_the_fast_file_by_its_name(tmp_path):
    scene = render_scene(14, 0, SCENE)
    pair = []
    for view in ("left", "right"):
        path = tmp_path / f"{view}.png"
        cv2.imwrite(str(path), scene[view][..., ::-1])
        pair.append(str(path))
    out = tmp_path / "fast_adapted.safetensors"
    args = ["--weights", "fast", "--iterations", "1", "--num-disparities", "32", "--threads", "1"]
    assert main(["adapt", str(out), "--pair", *pair, *args, "--quiet"]) == 0
    model, meta = load_weights(out)
    assert meta["adapted_from"] == "fast"
    assert model.config.camera_refinement_search == 0 and model.config.convex_upsampling == 0
