# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Real stereo and edge datasets, read from their published file layouts.

Every stereo dataset yields ``StereoSample`` dicts, keyed like the synthetic scenes:
``left``/``right`` H x W x 3 uint8 RGB and ``disparity`` float32 H x W in left-image pixels
with **invalid (unknown, unlabelled in sparse ground truth, or non-finite) pixels = 0.0**, or
``None`` where the split has no ground truth. BSDS500 yields ``EdgeSample`` dicts. Datasets
open from ``KIND:ROOT`` specs (``open_dataset``); ``TorchDataset`` adapts any of them (or the
synthetic set) to ``torch.utils.data.DataLoader``, with an optional random crop.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple, Sequence, TypedDict

import cv2
import numpy as np
import torch

from .pfm import read_pfm

__all__ = [
    "DatasetError",
    "StereoSample",
    "EdgeSample",
    "MiddleburyCalib",
    "read_rgb",
    "read_disparity",
    "read_kitti_disparity",
    "write_kitti_disparity",
    "read_middlebury_calib",
    "motorcycle",
    "MOTORCYCLE_CALIB",
    "SceneFlow",
    "Kitti2012",
    "Kitti2015",
    "Middlebury2014",
    "BSDS500",
    "DATASETS",
    "open_dataset",
    "TorchDataset",
]


class DatasetError(ValueError):
    """A dataset folder or file does not follow its published layout."""


class StereoSample(TypedDict):
    left: np.ndarray  # [H, W, 3] uint8 RGB
    right: np.ndarray  # [H, W, 3] uint8 RGB
    disparity: np.ndarray | None  # [H, W] float32, 0 = invalid; None: no ground truth
    name: str


class EdgeSample(TypedDict):
    # [H, W, 3] uint8 RGB, keyed as the image the edge branch sees in stereo samples
    left: np.ndarray
    edge: np.ndarray  # [H, W] float32 in [0, 1]: fraction of annotators marking a boundary
    name: str


class MiddleburyCalib(NamedTuple):
    """Middlebury 2014 ``calib.txt``; depth Z = baseline * f / (d + doffs)."""

    cam0: np.ndarray  # [3, 3] intrinsics of the left camera
    cam1: np.ndarray  # [3, 3] intrinsics of the right camera
    doffs: float  # x-difference of the principal points, cx1 - cx0
    baseline: float  # mm
    width: int
    height: int
    ndisp: int  # conservative bound on the disparity range
    vmin: float | None  # tight disparity range, for visualisation
    vmax: float | None

    def depth(self, disparity: np.ndarray) -> np.ndarray:
        """Depth in mm; NaN where ``disparity`` is invalid (<= 0 or non-finite)."""
        disparity = np.asarray(disparity, dtype=np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = self.baseline * self.cam0[0, 0] / (disparity + self.doffs)
        return np.where(np.isfinite(disparity) & (disparity > 0), depth, np.nan).astype(np.float32)


def read_rgb(path: str | Path) -> np.ndarray:
    """Any image file cv2 reads -> H x W x 3 uint8 RGB (grey images are replicated)."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"cannot read image file {path}: missing or not an image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _valid_or_zero(disparity: np.ndarray) -> np.ndarray:
    disparity = np.asarray(disparity, dtype=np.float32)
    return np.where(np.isfinite(disparity) & (disparity > 0), disparity, np.float32(0.0))


def read_kitti_disparity(path: str | Path) -> np.ndarray:
    """KITTI disparity PNG: uint16 / 256 px, 0 = invalid (KITTI devkit ``disp_read``)."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DatasetError(f"cannot read disparity file {path}: missing or not a PNG")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise DatasetError(
            f"disparity file {path}: expected a single-channel 16-bit PNG (KITTI: disparity x "
            f"256), got {raw.dtype} {raw.shape}"
        )
    return raw.astype(np.float32) / 256.0


def write_kitti_disparity(path: str | Path, disparity: np.ndarray) -> Path:
    """Write disparity as a KITTI 16-bit PNG (x 256, clipped to 1..65535; 0 = invalid)."""
    path = Path(path)
    disparity = _valid_or_zero(disparity)
    raw = np.where(disparity > 0, np.clip(np.round(disparity * 256.0), 1, 65535), 0).astype(
        np.uint16
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), raw):
        raise DatasetError(f"cannot write disparity file {path}")
    return path


def read_disparity(path: str | Path) -> np.ndarray:
    """Ground-truth disparity from ``.pfm`` (inf = unknown), KITTI 16-bit ``.png`` or
    ``.npy``; invalid -> 0."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        disparity = read_pfm(path)
        if disparity.ndim != 2:
            raise DatasetError(
                f"disparity file {path}: expected a single-channel PFM ('Pf'), got "
                f"{disparity.shape}"
            )
    elif suffix == ".png":
        disparity = read_kitti_disparity(path)
    elif suffix == ".npy":
        disparity = np.load(path)
        if disparity.ndim != 2:
            raise DatasetError(
                f"disparity file {path}: expected an H x W array, got shape {disparity.shape}"
            )
    else:
        raise DatasetError(
            f"disparity file {path}: expected a .pfm, 16-bit .png (KITTI) or .npy file"
        )
    return _valid_or_zero(disparity)


def read_middlebury_calib(path: str | Path) -> MiddleburyCalib:
    """Parse a Middlebury 2014 ``calib.txt`` (``key=value`` lines, matrices as ``[a
    b c; d e f; g h i]``)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"Middlebury calibration file {path} does not exist")
    values: dict[str, str] = {}
    for line in path.read_text().splitlines():
        if "=" in line:
            key, value = line.split("=", 1)
            values[key.strip()] = value.strip()
    missing = [
        k
        for k in ("cam0", "cam1", "doffs", "baseline", "width", "height", "ndisp")
        if k not in values
    ]
    if missing:
        raise DatasetError(
            f"Middlebury calibration file {path}: missing {missing}; expected cam0, cam1, doffs, "
            "baseline, width, height, ndisp"
        )

    def matrix(key: str) -> np.ndarray:
        try:
            rows = [[float(v) for v in row.split()] for row in values[key].strip("[]").split(";")]
            return np.array(rows, dtype=np.float64).reshape(3, 3)
        except ValueError as exc:
            raise DatasetError(
                f"Middlebury calibration file {path}: {key} must be a 3x3 matrix '[a b c; d e f; "
                f"g h i]', got {values[key]!r}"
            ) from exc

    try:
        optional = {k: float(values[k]) if k in values else None for k in ("vmin", "vmax")}
        return MiddleburyCalib(
            cam0=matrix("cam0"),
            cam1=matrix("cam1"),
            doffs=float(values["doffs"]),
            baseline=float(values["baseline"]),
            width=int(values["width"]),
            height=int(values["height"]),
            ndisp=int(values["ndisp"]),
            **optional,
        )
    except ValueError as exc:
        raise DatasetError(f"Middlebury calibration file {path}: {exc}") from exc


# skimage.data.stereo_motorcycle()'s calibration (its docstring): Middlebury's, for the 1/4-size
# images.
MOTORCYCLE_CALIB = MiddleburyCalib(
    cam0=np.array([[994.978, 0.0, 311.193], [0.0, 994.978, 254.877], [0.0, 0.0, 1.0]]),
    cam1=np.array([[994.978, 0.0, 311.193 + 31.086], [0.0, 994.978, 254.877], [0.0, 0.0, 1.0]]),
    doffs=31.086,
    baseline=193.001,
    width=741,
    height=500,
    ndisp=70,
    vmin=None,
    vmax=None,
)


def motorcycle() -> StereoSample:
    """Middlebury 2014 Motorcycle as scikit-image ships it (741 x 500); its inf (unknown) -> 0."""
    from skimage import data

    left, right, disparity = data.stereo_motorcycle()
    return StereoSample(
        left=left, right=right, disparity=_valid_or_zero(disparity), name="Motorcycle"
    )


def _load_pair(left: Path, right: Path, disparity: Path | None, name: str) -> StereoSample:
    sample = StereoSample(
        left=read_rgb(left),
        right=read_rgb(right),
        disparity=read_disparity(disparity) if disparity else None,
        name=name,
    )
    gt = sample["disparity"]
    if sample["left"].shape != sample["right"].shape or (
        gt is not None and gt.shape != sample["left"].shape[:2]
    ):
        shapes = (sample["left"].shape, sample["right"].shape, None if gt is None else gt.shape)
        raise DatasetError(
            f"pair {name}: left {left}, right {right} and disparity {disparity} differ in size: "
            f"{shapes}"
        )
    return sample


class _PairList:
    """A list of (left, right, disparity or None, name) file tuples, loaded on access."""

    files: list[tuple[Path, Path, Path | None, str]]

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, index: int) -> StereoSample:
        return _load_pair(*self.files[index])

    def _require(self, root: Path, layout: str) -> None:
        if not self.files:
            raise DatasetError(
                f"{type(self).__name__}: no stereo pairs found under {root}; expected {layout}"
            )
        missing = [
            p
            for left, right, disp, _ in self.files
            for p in (left, right, disp)
            if p is not None and not p.is_file()
        ]
        if missing:
            raise DatasetError(
                f"{type(self).__name__} under {root}: {len(missing)} files missing, e.g. "
                f"{missing[0]}; expected {layout}"
            )


class SceneFlow(_PairList):
    """FlyingThings3D, Driving and Monkaa (Mayer et al., CVPR 2016) in the published layout.

    ``root`` holds ``frames_cleanpass`` (or ``frames_finalpass``) and ``disparity`` side by side,
    or subfolders that do (e.g. ``FlyingThings3D/``, ``Driving/``, ``Monkaa/``). ``split``
    keeps FlyingThings3D's ``TRAIN`` or ``TEST`` part.
    """

    def __init__(
        self, root: str | Path, rendering: str = "clean", split: str | None = None
    ) -> None:
        root = Path(root)
        if rendering not in ("clean", "final"):
            raise ValueError(f"SceneFlow rendering must be 'clean' or 'final', got {rendering!r}")
        frames_name = f"frames_{rendering}pass"
        bases = [root] + (sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else [])
        self.files = []
        for base in bases:
            frames, disparity = base / frames_name, base / "disparity"
            if not (frames.is_dir() and disparity.is_dir()):
                continue
            for left in sorted(frames.rglob("left/*.png")):
                rel = left.parent.parent.relative_to(frames)
                if split is not None and (not rel.parts or rel.parts[0].upper() != split.upper()):
                    continue
                name = str(base.relative_to(root) / rel / left.stem)
                self.files.append(
                    (
                        left,
                        left.parent.parent / "right" / left.name,
                        disparity / rel / "left" / f"{left.stem}.pfm",
                        name,
                    )
                )
        layout = (
            f"{frames_name}/<...>/left|right/*.png and disparity/<...>/left/*.pfm, in root or in "
            "its subfolders"
        )
        self._require(root, layout + (f", split {split!r}" if split else ""))


class _Kitti(_PairList):
    """KITTI stereo: ``<split>/<left>/*_10.png`` with ground truth in ``<split>/<gt>/*_10.png``."""

    IMAGES: dict[str, tuple[str, str]]
    GROUND_TRUTH: dict[str, str]

    def __init__(
        self,
        root: str | Path,
        split: str = "training",
        occlusion: str = "occ",
        images: str | None = None,
    ) -> None:
        root = Path(root)
        if split not in ("training", "testing"):
            raise ValueError(
                f"{type(self).__name__} split must be 'training' or 'testing', got {split!r}"
            )
        if occlusion not in self.GROUND_TRUTH:
            raise ValueError(
                f"{type(self).__name__} occlusion must be one of {sorted(self.GROUND_TRUTH)}, got "
                f"{occlusion!r}"
            )
        if images is not None and images not in self.IMAGES:
            raise ValueError(
                f"{type(self).__name__} images must be one of {sorted(self.IMAGES)}, got {images!r}"
            )
        kinds = [images] if images else list(self.IMAGES)
        image_dirs = "|".join(",".join(self.IMAGES[k]) for k in kinds)
        layout = f"{split}/{{{image_dirs}}}/*_10.png"
        if split == "training":
            layout += f" and {split}/{self.GROUND_TRUTH[occlusion]}/*_10.png"
        layout += " under root or in root itself"
        found = [
            (b, k) for b in (root / split, root) for k in kinds if (b / self.IMAGES[k][0]).is_dir()
        ]
        self.files = []
        if found:
            base, kind = found[0]
            left_dir, right_dir = (base / d for d in self.IMAGES[kind])
            gt_dir = base / self.GROUND_TRUTH[occlusion] if split == "training" else None
            for left in sorted(left_dir.glob("*_10.png")):
                self.files.append(
                    (left, right_dir / left.name, gt_dir / left.name if gt_dir else None, left.stem)
                )
        self._require(root, layout)


class Kitti2012(_Kitti):
    """KITTI 2012 stereo (Geiger et al., CVPR 2012): colored_0/1 or image_0/1
    (grey), disp_occ / disp_noc."""

    IMAGES = {"colored": ("colored_0", "colored_1"), "gray": ("image_0", "image_1")}
    GROUND_TRUTH = {"occ": "disp_occ", "noc": "disp_noc"}


class Kitti2015(_Kitti):
    """KITTI 2015 stereo (Menze and Geiger, CVPR 2015): image_2/3, disp_occ_0 / disp_noc_0."""

    IMAGES = {"colored": ("image_2", "image_3")}
    GROUND_TRUTH = {"occ": "disp_occ_0", "noc": "disp_noc_0"}


class Middlebury2014(_PairList):
    """Middlebury 2014 (Scharstein et al., GCPR 2014): scene folders with im0.png,
    im1.png, disp0.pfm, calib.txt.

    ``root`` is one scene folder or a folder of them; MiddEval3's ``disp0GT.pfm`` is read too.
    ``right_image`` picks a variant view (``im1E.png``, ``im1L.png``).
    """

    def __init__(self, root: str | Path, right_image: str = "im1.png") -> None:
        root = Path(root)
        scenes = (
            [root]
            if (root / "im0.png").is_file()
            else sorted(p.parent for p in root.glob("*/im0.png"))
        )
        self.files, self.calib_files = [], []
        for scene in scenes:
            gt = next(
                (scene / n for n in ("disp0.pfm", "disp0GT.pfm") if (scene / n).is_file()), None
            )
            self.files.append((scene / "im0.png", scene / right_image, gt, scene.name))
            self.calib_files.append(scene / "calib.txt")
        self._require(
            root, f"<scene>/im0.png, <scene>/{right_image}, <scene>/disp0.pfm, <scene>/calib.txt"
        )

    def calibration(self, index: int) -> MiddleburyCalib:
        return read_middlebury_calib(self.calib_files[index])


class BSDS500:
    """BSDS500 (Arbelaez et al., TPAMI 2011): images/<split>/*.jpg, groundTruth/<split>/*.mat.

    Each .mat holds a cell array ``groundTruth`` of structs with ``Boundaries``; the label is
    their mean over annotators. ``root`` is the ``data`` folder or a folder above it (``BSR/``).
    """

    def __init__(self, root: str | Path, split: str = "train") -> None:
        root = Path(root)
        if split not in ("train", "val", "test"):
            raise ValueError(f"BSDS500 split must be 'train', 'val' or 'test', got {split!r}")
        candidates = (
            root,
            root / "data",
            root / "BSDS500" / "data",
            root / "BSR" / "BSDS500" / "data",
        )
        base = next(
            (
                b
                for b in candidates
                if (b / "images" / split).is_dir() and (b / "groundTruth" / split).is_dir()
            ),
            None,
        )
        self.files = []
        if base is not None:
            self.files = [
                (img, base / "groundTruth" / split / f"{img.stem}.mat")
                for img in sorted((base / "images" / split).glob("*.jpg"))
            ]
        layout = (
            f"images/{split}/*.jpg and groundTruth/{split}/*.mat in root, root/data or "
            "root/BSR/BSDS500/data"
        )
        if not self.files:
            raise DatasetError(f"BSDS500: no images found under {root}; expected {layout}")
        missing = [mat for _, mat in self.files if not mat.is_file()]
        if missing:
            raise DatasetError(
                f"BSDS500 under {root}: {len(missing)} ground-truth files missing, e.g. "
                f"{missing[0]}; expected {layout}"
            )

    def __len__(self) -> int:
        return len(self.files)

    def __getitem__(self, index: int) -> EdgeSample:
        from scipy.io import loadmat

        image_path, mat_path = self.files[index]
        image = read_rgb(image_path)
        try:
            cells = loadmat(str(mat_path))["groundTruth"]
            maps = [
                np.asarray(cell["Boundaries"][0, 0] if cell.dtype.names else cell, dtype=np.float32)
                for cell in cells.ravel()
            ]
        except (KeyError, ValueError, IndexError, TypeError, OSError) as exc:
            raise DatasetError(
                f"BSDS500 ground truth {mat_path}: expected a 'groundTruth' cell array of structs "
                f"with 'Boundaries' ({exc})"
            ) from exc
        if not maps or any(m.shape != image.shape[:2] for m in maps):
            raise DatasetError(
                f"BSDS500 ground truth {mat_path}: expected 'Boundaries' maps of the image size "
                f"{image.shape[:2]}, got {[m.shape for m in maps]}"
            )
        return EdgeSample(
            left=image,
            edge=np.clip(np.mean(maps, axis=0), 0.0, 1.0).astype(np.float32),
            name=image_path.stem,
        )


DATASETS = {
    "sceneflow": SceneFlow,
    "kitti2012": Kitti2012,
    "kitti2015": Kitti2015,
    "middlebury": Middlebury2014,
    "bsds500": BSDS500,
}


def open_dataset(spec: str):
    """``KIND:ROOT`` (KIND one of ``DATASETS``) -> that dataset with its default options."""
    kind, sep, root = spec.partition(":")
    if not sep or not root or kind.lower() not in DATASETS:
        raise DatasetError(
            f"dataset spec {spec!r}: expected KIND:ROOT with KIND one of {sorted(DATASETS)}"
        )
    return DATASETS[kind.lower()](root)


class TorchDataset(torch.utils.data.Dataset):
    """Tensors for a DataLoader from any dataset yielding dicts of arrays.

    uint8 H x W x 3 images -> [3, H, W] float32 in [0, 1]; H x W maps -> [1, H, W] float32; strings
    and numbers pass through, None fields are dropped. ``crop_size`` (height, width) cuts one random
    window, the same in every field (disparity is unchanged by a shared crop).
    """

    def __init__(self, dataset: Sequence[Any], crop_size: tuple[int, int] | None = None) -> None:
        if crop_size is not None and (len(crop_size) != 2 or min(crop_size) < 1):
            raise ValueError(f"crop_size must be (height, width) >= 1, got {crop_size}")
        self.dataset, self.crop_size = dataset, crop_size

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict[str, Any]:
        fields = self.dataset[index]
        arrays = {k: v for k, v in fields.items() if isinstance(v, np.ndarray)}
        if self.crop_size is not None and arrays:
            height, width = next(iter(arrays.values())).shape[:2]
            ch, cw = self.crop_size
            if ch > height or cw > width:
                raise DatasetError(
                    f"{type(self.dataset).__name__}[{index}]: crop {ch} x {cw} is larger than the "
                    f"sample, {height} x {width}"
                )
            y = int(torch.randint(0, height - ch + 1, ()).item())
            x = int(torch.randint(0, width - cw + 1, ()).item())
            arrays = {k: v[y : y + ch, x : x + cw] for k, v in arrays.items()}
        out: dict[str, Any] = {k: v for k, v in fields.items() if isinstance(v, (str, int, float))}
        for key, value in arrays.items():
            tensor = torch.from_numpy(np.ascontiguousarray(value))
            if value.ndim == 3:
                tensor = tensor.permute(2, 0, 1)
            else:
                tensor = tensor.unsqueeze(0)
            out[key] = tensor.float().div_(255.0) if value.dtype == np.uint8 else tensor.float()
        return out
