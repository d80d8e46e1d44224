# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Real-dataset loaders: small files written in each published format, read back."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from scipy.io import savemat

from edgestereo_ros.data.loaders import (
    BSDS500,
    DatasetError,
    Kitti2012,
    Kitti2015,
    Middlebury2014,
    SceneFlow,
    TorchDataset,
    open_dataset,
    read_disparity,
    read_kitti_disparity,
    read_middlebury_calib,
    write_kitti_disparity,
)
from edgestereo_ros.data.pfm import read_pfm, write_pfm

H, W = 6, 8
RNG = np.random.default_rng(0)


def _image(path: Path, value: int = 0) -> np.ndarray:
    """Write a random RGB PNG/JPG; returns the RGB array."""
    rgb = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
    rgb[0, 0] = value
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return rgb


def _kitti_png(path: Path) -> np.ndarray:
    """A sparse KITTI disparity PNG (uint16 = d * 256, 0 = invalid); returns d."""
    raw = RNG.integers(1, 60 * 256, (H, W)).astype(np.uint16)
    raw[::2, ::3] = 0
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), raw)
    return raw.astype(np.float32) / 256.0


@pytest.mark.parametrize("little_endian", [True, False])
@pytest.mark.parametrize("shape", [(H, W), (H, W, 3)])
def test_pfm_round_trip(tmp_path, little_endian, shape):
    data = RNG.normal(size=shape).astype(np.float32)
    data.flat[0] = np.inf
    path = write_pfm(tmp_path / "x.pfm", data, little_endian=little_endian)
    scale = path.read_bytes().split(b"\n")[2]
    assert float(scale) == (-1.0 if little_endian else 1.0)
    np.testing.assert_array_equal(read_pfm(path), data)


def test_pfm_rows_are_stored_bottom_to_top(tmp_path):
    path = tmp_path / "hand.pfm"
    # 2 x 1 grey map, little endian; the first stored row is the image's bottom row
    path.write_bytes(b"Pf\n1 2\n-1.0\n" + np.array([2.0, 1.0], "<f4").tobytes())
    np.testing.assert_array_equal(read_pfm(path), [[1.0], [2.0]])


def test_pfm_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.pfm"
    bad.write_bytes(b"P6\n1 1\n255\n\0\0\0")
    with pytest.raises(ValueError, match="bad.pfm.*'PF' or 'Pf'"):
        read_pfm(bad)
    short = tmp_path / "short.pfm"
    short.write_bytes(b"Pf\n4 4\n-1\n" + b"\0" * 8)
    with pytest.raises(ValueError, match="short.pfm.*64 data bytes"):
        read_pfm(short)


def test_kitti_png_round_trip(tmp_path):
    disp = np.array([[0.0, 1.5, 300.0], [np.nan, -2.0, 1e-4]], np.float32)
    back = read_kitti_disparity(write_kitti_disparity(tmp_path / "d.png", disp))
    np.testing.assert_allclose(back, [[0.0, 1.5, 65535 / 256], [0.0, 0.0, 1 / 256]])
    assert read_disparity(tmp_path / "d.png").dtype == np.float32
    assert cv2.imwrite(str(tmp_path / "rgb.png"), np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(DatasetError, match="rgb.png.*16-bit"):
        read_kitti_disparity(tmp_path / "rgb.png")


def test_read_disparity_marks_inf_invalid(tmp_path):
    write_pfm(tmp_path / "d.pfm", np.array([[np.inf, 3.0]], np.float32))
    np.testing.assert_array_equal(read_disparity(tmp_path / "d.pfm"), [[0.0, 3.0]])
    with pytest.raises(DatasetError, match="d.txt.*expected a .pfm"):
        read_disparity(tmp_path / "d.txt")


def test_scene_flow_layouts(tmp_path):
    expected = {}
    for rel in (
        "FlyingThings3D/{}/TRAIN/A/0000",
        "FlyingThings3D/{}/TEST/B/0001",
        "Monkaa/{}/a_rain_of_stones_x2",
        "Driving/{}/35mm_focallength/scene_forwards/fast",
    ):
        left = _image(tmp_path / rel.format("frames_cleanpass") / "left" / "0006.png")
        _image(tmp_path / rel.format("frames_cleanpass") / "right" / "0006.png")
        _image(tmp_path / rel.format("frames_finalpass") / "left" / "0006.png")
        _image(tmp_path / rel.format("frames_finalpass") / "right" / "0006.png")
        disp = RNG.uniform(0.5, 40, (H, W)).astype(np.float32)
        write_pfm(tmp_path / rel.format("disparity") / "left" / "0006.pfm", disp)
        expected[rel.format("").replace("//", "/") + "/0006"] = (left, disp)
    data = SceneFlow(tmp_path)
    assert len(data) == 4
    for sample in (data[i] for i in range(len(data))):
        left, disp = expected[sample["name"]]
        np.testing.assert_array_equal(sample["left"], left)
        np.testing.assert_array_equal(sample["disparity"], disp)
        assert sample["right"].shape == (H, W, 3) and sample["right"].dtype == np.uint8
    assert len(SceneFlow(tmp_path / "FlyingThings3D", rendering="final", split="TRAIN")) == 1
    assert len(SceneFlow(tmp_path / "Monkaa")) == 1


def test_scene_flow_errors(tmp_path):
    with pytest.raises(
        DatasetError, match=r"no stereo pairs found under .*expected frames_cleanpass/"
    ):
        SceneFlow(tmp_path)
    _image(tmp_path / "frames_cleanpass" / "s" / "left" / "0000.png")
    (tmp_path / "disparity").mkdir()
    with pytest.raises(DatasetError, match="2 files missing"):
        SceneFlow(tmp_path)


@pytest.mark.parametrize(
    "cls, folders",
    [
        (Kitti2012, ("colored_0", "colored_1", "disp_occ", "disp_noc")),
        (Kitti2015, ("image_2", "image_3", "disp_occ_0", "disp_noc_0")),
    ],
)
def test_kitti_layouts(tmp_path, cls, folders):
    left_dir, right_dir, occ_dir, noc_dir = (tmp_path / "training" / f for f in folders)
    left = _image(left_dir / "000000_10.png")
    _image(left_dir / "000000_11.png")  # the next frame has no ground truth: not a pair
    _image(right_dir / "000000_10.png")
    occ = _kitti_png(occ_dir / "000000_10.png")
    noc = _kitti_png(noc_dir / "000000_10.png")
    _image(tmp_path / "testing" / folders[0] / "000003_10.png")
    _image(tmp_path / "testing" / folders[1] / "000003_10.png")

    data = cls(tmp_path)
    assert len(data) == 1 and data[0]["name"] == "000000_10"
    np.testing.assert_array_equal(data[0]["left"], left)
    np.testing.assert_array_equal(data[0]["disparity"], occ)
    np.testing.assert_array_equal(cls(tmp_path / "training", occlusion="noc")[0]["disparity"], noc)
    assert cls(tmp_path, split="testing")[0]["disparity"] is None
    assert open_dataset(f"{cls.__name__.lower()}:{tmp_path}")[0]["name"] == "000000_10"
    with pytest.raises(
        DatasetError, match=f"{cls.__name__}: no stereo pairs found under .*{folders[0]}"
    ):
        cls(tmp_path / "testing" / folders[0])


def test_kitti2012_gray_images(tmp_path):
    grey = RNG.integers(0, 256, (H, W), dtype=np.uint8)
    for folder in ("image_0", "image_1"):
        (tmp_path / folder).mkdir()
        cv2.imwrite(str(tmp_path / folder / "000001_10.png"), grey)
    _kitti_png(tmp_path / "disp_occ" / "000001_10.png")
    sample = Kitti2012(tmp_path)[0]
    assert sample["left"].shape == (H, W, 3)
    np.testing.assert_array_equal(sample["left"][..., 1], grey)


CALIB = """cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]
cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]
doffs=131.111
baseline=193.001
width=2964
height=1988
ndisp=280
isint=0
vmin=31
vmax=257
dyavg=0.918
dymax=1.516
"""


def test_middlebury_2014(tmp_path):
    scene = tmp_path / "Adirondack-perfect"
    left = _image(scene / "im0.png")
    _image(scene / "im1.png")
    _image(scene / "im1E.png")
    disp = RNG.uniform(30, 250, (H, W)).astype(np.float32)
    disp[1, 2] = np.inf
    write_pfm(scene / "disp0.pfm", disp)
    (scene / "calib.txt").write_text(CALIB)

    data = Middlebury2014(tmp_path)
    sample = data[0]
    assert sample["name"] == "Adirondack-perfect"
    np.testing.assert_array_equal(sample["left"], left)
    assert sample["disparity"][1, 2] == 0.0
    np.testing.assert_array_equal(sample["disparity"][0], disp[0])
    assert len(Middlebury2014(scene, right_image="im1E.png")) == 1

    calib = data.calibration(0)
    assert calib.cam0[0, 0] == pytest.approx(3997.684) and calib.cam1[0, 2] == pytest.approx(
        1307.839
    )
    assert (calib.doffs, calib.baseline, calib.width, calib.height, calib.ndisp) == (
        131.111,
        193.001,
        2964,
        1988,
        280,
    )
    assert (calib.vmin, calib.vmax) == (31.0, 257.0)
    depth = calib.depth(np.array([[100.0, 0.0]]))
    assert depth[0, 0] == pytest.approx(193.001 * 3997.684 / 231.111, rel=1e-5) and np.isnan(
        depth[0, 1]
    )


def test_middlebury_errors(tmp_path):
    (tmp_path / "calib.txt").write_text("cam0=[1 0 0; 0 1 0; 0 0 1]\n")
    with pytest.raises(DatasetError, match="calib.txt: missing .*'cam1'"):
        read_middlebury_calib(tmp_path / "calib.txt")
    with pytest.raises(
        DatasetError, match="Middlebury2014: no stereo pairs found .*<scene>/im0.png"
    ):
        Middlebury2014(tmp_path)


def _bsds_mat(path: Path, boundaries: list[np.ndarray]) -> None:
    """The BSDS500 layout: a 1 x N cell array 'groundTruth' of structs
    (Segmentation, Boundaries)."""
    cells = np.empty((1, len(boundaries)), dtype=object)
    for k, b in enumerate(boundaries):
        cells[0, k] = {
            "Segmentation": np.ones(b.shape, np.uint16),
            "Boundaries": b.astype(np.uint8),
        }
    path.parent.mkdir(parents=True, exist_ok=True)
    savemat(str(path), {"groundTruth": cells})


def test_bsds500(tmp_path):
    data_dir = tmp_path / "BSR" / "BSDS500" / "data"
    image = _image(data_dir / "images" / "val" / "3096.jpg")
    a = np.zeros((H, W))
    a[2, :] = 1
    b = np.zeros((H, W))
    b[2, :4] = 1
    b[4, 1] = 1
    _bsds_mat(data_dir / "groundTruth" / "val" / "3096.mat", [a, b])

    sample = BSDS500(tmp_path, split="val")[0]
    assert sample["name"] == "3096" and sample["left"].shape == image.shape
    np.testing.assert_allclose(sample["edge"], (a + b) / 2)
    assert sample["edge"].dtype == np.float32
    with pytest.raises(DatasetError, match="images/train/\\*.jpg and groundTruth/train/\\*.mat"):
        BSDS500(tmp_path, split="train")


def test_open_dataset_rejects_unknown_kinds(tmp_path):
    with pytest.raises(DatasetError, match="expected KIND:ROOT with KIND one of"):
        open_dataset(f"eth3d:{tmp_path}")


def test_torch_dataset_random_crop(tmp_path):
    torch.manual_seed(0)
    for i in range(3):
        _image(tmp_path / "training" / "image_2" / f"00000{i}_10.png")
        _image(tmp_path / "training" / "image_3" / f"00000{i}_10.png")
        _kitti_png(tmp_path / "training" / "disp_occ_0" / f"00000{i}_10.png")
    source = Kitti2015(tmp_path)
    loader = torch.utils.data.DataLoader(TorchDataset(source, crop_size=(4, 5)), batch_size=3)
    batch = next(iter(loader))
    assert batch["left"].shape == (3, 3, 4, 5) and batch["left"].dtype == torch.float32
    assert batch["disparity"].shape == (3, 1, 4, 5) and batch["name"] == [
        "000000_10",
        "000001_10",
        "000002_10",
    ]
    assert 0.0 <= batch["left"].min() and batch["left"].max() <= 1.0
    full = TorchDataset(source)[0]
    assert torch.equal(full["disparity"][0], torch.from_numpy(source[0]["disparity"]))
    crop = TorchDataset(source, crop_size=(4, 5))[0]
    windows = [
        (y, x)
        for y in range(H - 3)
        for x in range(W - 4)
        if torch.equal(full["left"][:, y : y + 4, x : x + 5], crop["left"])
    ]
    assert len(windows) == 1  # the crop is one window, the same in every field
    ((y, x),) = windows
    assert torch.equal(full["disparity"][:, y : y + 4, x : x + 5], crop["disparity"])
    with pytest.raises(DatasetError, match="crop 7 x 5 is larger than the sample, 6 x 8"):
        TorchDataset(source, crop_size=(7, 5))[0]
