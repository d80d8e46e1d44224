# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo infer`` and the visualisation helpers."""

import cv2
import numpy as np
import pytest
import torch

from edgestereo_ros.data.loaders import (
    MOTORCYCLE_CALIB,
    read_kitti_disparity,
    read_middlebury_calib,
)
from edgestereo_ros.data.pfm import read_pfm, write_pfm
from edgestereo_ros.model import build_model, save_weights
from edgestereo_ros.tools.cli import main
from edgestereo_ros.tools.infer import write_outputs
from edgestereo_ros.tools.visualize import colorize_disparity, disparity_range, edge_to_png

torch.set_num_threads(1)
H, W = 40, 72


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return save_weights(build_model("lite"), tmp_path_factory.mktemp("w") / "w.safetensors")


@pytest.fixture
def pair(tmp_path):
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 256, (H, W + 8, 3), dtype=np.uint8)
    left, right = tmp_path / "scene_left.png", tmp_path / "scene_right.png"
    cv2.imwrite(str(left), texture[:, :W])
    cv2.imwrite(str(right), texture[:, 8:])
    return left, right


def test_infer_writes_every_map(weights, pair, tmp_path, capsys):
    gt = tmp_path / "gt.pfm"
    write_pfm(gt, np.full((H, W), 8.0, np.float32))
    out = tmp_path / "out"
    assert (
        main(
            [
                "infer",
                str(pair[0]),
                str(pair[1]),
                "--out",
                str(out),
                "--weights",
                str(weights),
                "--gt",
                str(gt),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert f"EdgeStereo lite: {W}x{H} pair" in text and " ms" in text and "accuracy: EPE " in text
    disp = np.load(out / "scene_left_disp.npy")
    assert disp.shape == (H, W) and disp.dtype == np.float32
    np.testing.assert_array_equal(read_pfm(out / "scene_left_disp.pfm"), disp)
    assert read_kitti_disparity(out / "scene_left_disp.png").shape == (H, W)
    color = cv2.imread(str(out / "scene_left_disp_color.png"))
    assert color.shape[0] == H and color.shape[1] > W
    assert cv2.imread(str(out / "scene_left_edge.png"), cv2.IMREAD_UNCHANGED).shape == (H, W)
    assert "confidence source: head" in text or "confidence source: spread" in text
    assert "; step median not in the weights;" in text  # a preset's weights have none
    confidence = read_pfm(out / "scene_left_confidence.pfm")
    assert confidence.shape == (H, W) and confidence.min() >= 0.0 and confidence.max() <= 1.0
    png = cv2.imread(str(out / "scene_left_confidence.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint8
    np.testing.assert_array_equal(png, np.round(confidence * 255.0).astype(np.uint8))


def test_write_outputs_conventions(tmp_path):
    disp = np.array([[0.0, 1.0, 2.5], [np.nan, 300.0, -1.0]], np.float32)
    unit = np.array([[0.0, 0.5, 1.0], [1.0, 1.0, 1.0]], np.float32)
    paths = write_outputs(tmp_path, "x", disp, unit, confidence=unit[::-1].copy())
    assert [p.name for p in paths] == [
        "x_disp.png",
        "x_disp.pfm",
        "x_disp.npy",
        "x_disp_color.png",
        "x_edge.png",
        "x_confidence.png",
        "x_confidence.pfm",
    ]
    np.testing.assert_array_equal(
        cv2.imread(str(tmp_path / "x_confidence.png"), cv2.IMREAD_UNCHANGED)[1], [0, 128, 255]
    )
    np.testing.assert_array_equal(read_pfm(tmp_path / "x_confidence.pfm"), unit[::-1])
    raw = cv2.imread(str(tmp_path / "x_disp.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    # x 256, 0 = invalid, clipped
    np.testing.assert_array_equal(raw, [[0, 256, 640], [0, 65535, 0]])
    np.testing.assert_array_equal(
        cv2.imread(str(tmp_path / "x_edge.png"), cv2.IMREAD_UNCHANGED)[0], [0, 128, 255]
    )
    assert write_outputs(tmp_path, "y", disp, None)[-1].name == "y_disp_color.png"


def test_infer_argument_errors(weights, pair, tmp_path, capsys):
    assert main(["infer", str(pair[0]), "--out", str(tmp_path)]) == 2
    assert "expected LEFT and RIGHT" in capsys.readouterr().err
    assert main(["infer", str(pair[0]), str(tmp_path / "nope.png"), "--out", str(tmp_path)]) == 2
    assert "nope.png: missing or not an image" in capsys.readouterr().err
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((8, 8, 3), np.uint8))
    assert (
        main(["infer", str(pair[0]), str(small), "--out", str(tmp_path), "--weights", str(weights)])
        == 2
    )
    assert "differ in size" in capsys.readouterr().err


def test_colorize_disparity():
    disp = np.tile(np.linspace(1.0, 50.0, 120, dtype=np.float32), (150, 1))
    disp[:, :10] = 0.0
    image = colorize_disparity(disp)
    assert (
        image.dtype == np.uint8
        and image.shape[0] == 150
        and image.shape[1] > 120
        and image.shape[2] == 3
    )
    assert (image[:, :10] == 0).all()  # invalid pixels are black
    assert not (image[:, 10:120] == 0).all(axis=2).any()
    plain = colorize_disparity(disp, vmin=0.0, vmax=60.0, colorbar=False)
    assert plain.shape == (150, 120, 3)
    np.testing.assert_array_equal(plain[:, -1], plain[:1, -1].repeat(150, axis=0))
    with pytest.raises(ValueError, match="vmax must exceed vmin"):
        colorize_disparity(disp, vmin=5.0, vmax=5.0)
    with pytest.raises(ValueError, match="H x W disparity"):
        colorize_disparity(np.zeros((2, 2, 3)))


def test_disparity_range_and_edges():
    assert disparity_range(np.zeros((4, 4))) == (0.0, 1.0)
    lo, hi = disparity_range(np.arange(1, 101, dtype=np.float32).reshape(10, 10))
    assert lo == pytest.approx(1.99) and hi == pytest.approx(99.01)
    np.testing.assert_array_equal(
        edge_to_png(np.array([[-1.0, 0.25, 2.0, np.nan]])), [[0, 64, 255, 0]]
    )


def _ply_vertices(path) -> np.ndarray:
    header, _, body = path.read_bytes().partition(b"end_header\n")
    assert (
        b"property float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty "
        b"uchar green\nproperty uchar blue\n" in header
    )
    rows = np.frombuffer(body, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "u1", 3)])
    assert len(rows) == int(header.split(b"element vertex ")[1].split(b"\n")[0])
    return rows


def test_infer_with_a_calibration_writes_depth_and_the_cloud(weights, pair, tmp_path):
    calib = tmp_path / "calib.txt"
    calib.write_text(
        "cam0=[100 0 36; 0 100 20; 0 0 1]\ncam1=[100 0 40; 0 100 20; 0 0 "
        f"1]\ndoffs=4\nbaseline=120\nwidth={W}\nheight={H}\nndisp=16\n"
    )
    out = tmp_path / "out"
    assert (
        main(
            [
                "infer",
                str(pair[0]),
                str(pair[1]),
                "--out",
                str(out),
                "--weights",
                str(weights),
                "--calib",
                str(calib),
            ]
        )
        == 0
    )
    disp = np.load(out / "scene_left_disp.npy")
    depth = read_pfm(out / "scene_left_depth.pfm")
    # mm -> m
    np.testing.assert_allclose(
        depth, read_middlebury_calib(calib).depth(disp + 1e-9) / 1000.0, rtol=1e-5
    )
    rows = _ply_vertices(out / "scene_left_points.ply")
    assert len(rows) == H * W
    np.testing.assert_allclose(rows["z"], depth.ravel(), rtol=1e-6)
    np.testing.assert_array_equal(
        rows["rgb"], cv2.cvtColor(cv2.imread(str(pair[0])), cv2.COLOR_BGR2RGB).reshape(-1, 3)
    )
    np.testing.assert_allclose(
        rows["x"], ((np.arange(W) - 36.0) * depth / 100.0).ravel(), rtol=1e-5, atol=1e-7
    )


def test_infer_example_cloud_leaves_out_depth_discontinuities(tmp_path):
    out = tmp_path / "out"
    assert (
        main(["infer", "--example", "motorcycle", "--out", str(out), "--max-disparity-spread", "2"])
        == 0
    )
    depth = read_pfm(out / "motorcycle_depth.pfm")
    kept = np.isfinite(depth)
    assert 0.8 < kept.mean() < 0.98  # the shipped weights: about 90 % (bench/sparse_accuracy.py)
    assert len(_ply_vertices(out / "motorcycle_points.ply")) == kept.sum()
    disp = np.load(out / "motorcycle_disp.npy")
    np.testing.assert_allclose(depth[kept], MOTORCYCLE_CALIB.depth(disp)[kept] / 1000.0, rtol=1e-5)
    assert (
        main(
            ["infer", "--example", "motorcycle", "--out", str(out), "--max-disparity-spread", "-1"]
        )
        == 2
    )
    with_confidence = ["--max-disparity-spread", "2", "--min-confidence", "0.6"]
    assert main(["infer", "--example", "motorcycle", "--out", str(out), *with_confidence]) == 0
    confidence = read_pfm(out / "motorcycle_confidence.pfm")
    both = np.isfinite(read_pfm(out / "motorcycle_depth.pfm"))
    # either rule leaves a pixel out
    assert np.array_equal(both, kept & (confidence >= np.float32(0.6)))
    assert (
        both.sum() < kept.sum() and len(_ply_vertices(out / "motorcycle_points.ply")) == both.sum()
    )
    assert (
        main(["infer", "--example", "motorcycle", "--out", str(out), "--min-confidence", "2"]) == 2
    )
