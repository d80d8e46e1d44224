# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""StereoPredictor: numpy images in, numpy disparity and edge maps out."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, NamedTuple, overload

import numpy as np
import torch
import torch.nn.functional as F

from .confidence import spread_confidence
from .config import EdgeStereoConfig
from .layers import unit_float
from .traced import TracedEdgeStereo
from .weighted_median import weighted_median_at_steps
from .weights import WeightsError, load_weights

__all__ = [
    "StereoPredictor",
    "Prediction",
    "WeightsError",
    "DEFAULT_WEIGHTS",
    "SHIPPED_WEIGHTS",
    "shipped_or_path",
    "PREDICTOR_BACKENDS",
    "STEP_MEDIAN_WEIGHTINGS",
    "image_to_tensor",
    "resize_image",
    "scaled_size",
]

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "edgestereo_lite.safetensors"
# weights shipped beside the default, by the name that selects them in place of a path
SHIPPED_WEIGHTS = {
    "fast": WEIGHTS_DIR / "edgestereo_lite_fast.safetensors",
    "quarter": WEIGHTS_DIR / "edgestereo_quarter.safetensors",
}
# how from_pretrained runs the network, its default first
PREDICTOR_BACKENDS = ("trace", "eager")
# what weighs the step median's samples, its default first
STEP_MEDIAN_WEIGHTINGS = ("colour", "confidence")


def shipped_or_path(weights: str | Path) -> Path:
    """The shipped file a name of ``SHIPPED_WEIGHTS`` selects ('fast', 'quarter'), else
    ``weights`` itself as a path."""
    return SHIPPED_WEIGHTS.get(str(weights), Path(weights))


def _image_tensor(image: np.ndarray) -> torch.Tensor:
    """H x W x 3 RGB or H x W mono -> [1, 3, H, W], still in the image's dtype (no copy for RGB)."""
    array = np.asarray(image)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if array.ndim not in (2, 3) or (array.ndim == 3 and array.shape[2] != 3):
        raise ValueError(f"expected an H x W x 3 RGB or H x W mono image, got shape {array.shape}")
    if array.dtype == np.uint16:
        array = array.astype(np.float32) / np.float32(65535.0)
    elif np.issubdtype(array.dtype, np.floating):
        array = array.astype(np.float32, copy=False)
    elif array.dtype != np.uint8:
        raise ValueError(f"unsupported image dtype {array.dtype}: expected uint8, uint16 or float")
    tensor = torch.from_numpy(np.ascontiguousarray(array))
    if tensor.dim() == 2:
        return tensor.expand(1, 3, -1, -1)
    return tensor.permute(2, 0, 1).unsqueeze(0)


def _network_input(tensor: torch.Tensor) -> torch.Tensor:
    """[1, 3, H, W] uint8 or float -> float32 in [0, 1], channels_last."""
    return unit_float(tensor).contiguous(memory_format=torch.channels_last)


def image_to_tensor(image: np.ndarray) -> torch.Tensor:
    """H x W x 3 RGB or H x W mono (uint8, uint16 or float in [0, 1]) -> [1, 3, H, W] float32."""
    return unit_float(_image_tensor(image))


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """The (height, width) a network runs at for an input of ``height`` x
    ``width`` shrunk by ``scale``."""
    return max(1, round(height * scale)), max(1, round(width * scale))


def resize_image(image: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Antialiased bilinear resize of a [1, 3, H, W] uint8 or float image.

    uint8 images are resized before they become float: PyTorch's vectorised uint8 path is
    several times faster and differs from the float path by at most one grey level.
    """
    return F.interpolate(image, size=size, mode="bilinear", align_corners=False, antialias=True)


def _network_config(model: torch.nn.Module) -> EdgeStereoConfig:
    """The ``config`` of an EdgeStereo network or of a module wrapping one (TracedEdgeStereo)."""
    config = model.config
    if not isinstance(config, EdgeStereoConfig):
        raise TypeError(f"{type(model).__name__}.config is not an EdgeStereoConfig")
    return config


class Prediction(NamedTuple):
    """[H, W] tensors at the input size: disparity (px), edge probability and, when asked for,
    confidence (both in [0, 1]; None where not given)."""

    disparity: torch.Tensor
    edge: torch.Tensor | None
    confidence: torch.Tensor | None


def _to_input_size(map_: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """A [1, 1, h, w] probability map bilinearly at ``size``, as [H, W]."""
    if map_.shape[-2:] != size:
        map_ = F.interpolate(map_, size=size, mode="bilinear", align_corners=False)
    return map_[0, 0]


def _disparity_at(disparity: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """A [1, 1, h, w] disparity at ``size`` as [H, W], bilinearly, in that grid's pixels."""
    if disparity.shape[-2:] != size:
        scale = size[1] / disparity.shape[-1]
        disparity = F.interpolate(disparity, size=size, mode="bilinear", align_corners=False)
        disparity = disparity * scale
    return disparity[0, 0]


def _numpy(tensor: torch.Tensor | None) -> np.ndarray | None:
    return tensor.numpy().astype(np.float32, copy=False) if tensor is not None else None


class StereoPredictor:
    """Runs an EdgeStereo network (or a wrapper of one with its ``config``) on rectified pairs at
    ``inference_scale`` of their size."""

    def __init__(
        self,
        model: torch.nn.Module,
        num_threads: int | None = None,
        inference_scale: float | None = None,
        source: str = "",
    ) -> None:
        if num_threads is not None:
            if num_threads < 1:
                raise ValueError(f"num_threads must be >= 1, got {num_threads}")
            torch.set_num_threads(num_threads)
        self._config = _network_config(model)
        self.model = model.eval()
        # in place; torch's stubs lack the memory_format overload of Module.to
        self.model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.inference_scale = float(
            inference_scale if inference_scale is not None else self._config.inference_scale
        )
        if not 0.1 <= self.inference_scale <= 1.0:
            raise ValueError(f"inference_scale must lie in [0.1, 1.0], got {self.inference_scale}")
        self.source = source
        self._refines = bool(self._config.camera_refinement)
        self._step_median = self._config.step_median
        self._weighting = STEP_MEDIAN_WEIGHTINGS[0]

    @classmethod
    def from_pretrained(
        cls,
        path: str | Path | None = None,
        num_threads: int | None = None,
        inference_scale: float | None = None,
        backend: str = "trace",
    ) -> StereoPredictor:
        """Load a weights file (``path=None``: the weights shipped in the package; a name of
        ``SHIPPED_WEIGHTS``: that shipped file) and run it through ``backend``: ``trace``
        (TracedEdgeStereo, a frozen TorchScript graph per input size, traced on its first pair:
        the fast path) or ``eager`` (plain PyTorch)."""
        if backend not in PREDICTOR_BACKENDS:
            raise ValueError(
                f"unknown backend {backend!r}; expected one of {', '.join(PREDICTOR_BACKENDS)}"
            )
        if path is None or str(path) == "":
            if not DEFAULT_WEIGHTS.is_file():
                raise WeightsError(
                    f"no default weights are installed (expected {DEFAULT_WEIGHTS}); train them "
                    "with 'edgestereo train' or pass the path of a weights file"
                )
            path = DEFAULT_WEIGHTS
        path = shipped_or_path(path)
        model, _ = load_weights(path)
        network = TracedEdgeStereo(model) if backend == "trace" else model
        return cls(
            network, num_threads=num_threads, inference_scale=inference_scale, source=str(path)
        )

    @property
    def name(self) -> str:
        return f"{self._config.preset}{'' if self._config.edge else ' (CP-RPN)'}"

    @property
    def refines_on_camera_grid(self) -> bool:
        """Whether the camera refinement runs where it has work
        (``EdgeStereoConfig.refines_camera_grid_at``; never for weights without one)."""
        return self._refines

    @refines_on_camera_grid.setter
    def refines_on_camera_grid(self, value: bool) -> None:
        self._refines = bool(value) and bool(self._config.camera_refinement)

    @property
    def applies_step_median(self) -> bool:
        """Whether the disparity near its steps gets the weights' image-guided weighted median
        (``EdgeStereoConfig.step_median``; never for weights without one)."""
        return bool(self._step_median)

    @applies_step_median.setter
    def applies_step_median(self, value: bool) -> None:
        self._step_median = self._config.step_median if value else 0

    @property
    def step_median_weighting(self) -> str:
        """What weighs the step median's samples: ``colour`` (likeness to the pixel), or
        ``confidence`` (colour times the ConfidenceHead's confidence, computed on every pair;
        weights without a head, or a scale where it does not run, fall back to colour)."""
        if self._weighting == "confidence" and self.confidence_source == "head":
            return "confidence"
        return "colour"

    @step_median_weighting.setter
    def step_median_weighting(self, value: str) -> None:
        if value not in STEP_MEDIAN_WEIGHTINGS:
            raise ValueError(
                f"step median weighting {value!r}: expected one of {STEP_MEDIAN_WEIGHTINGS}"
            )
        self._weighting = value

    @property
    def step_median_state(self) -> str:
        """``on (R px, W weights)`` (its radius and weighting), ``off`` (switched off) or ``not
        in the weights``."""
        if not self._config.step_median:
            return "not in the weights"
        if not self._step_median:
            return "off"
        return f"on ({self._step_median} px, {self.step_median_weighting} weights)"

    @property
    def confidence_source(self) -> str:
        """Where ``predict(..., confidence=True)`` gets its confidence at this setting: ``head``
        (the learned ConfidenceHead) or ``spread`` (the local disparity spread)."""
        head = self._config.confidence_head and self.camera_refinement_state == "on"
        return "head" if head else "spread"

    @property
    def camera_refinement_state(self) -> str:
        """Whether the camera refinement runs, and if not, why: ``on``, ``off`` (switched off),
        ``skipped (inference_scale S)`` (the network's own estimate already lies on 1/2 of the
        camera) or ``not in the weights``."""
        if not self._config.camera_refinement:
            return "not in the weights"
        if not self._config.refines_camera_grid_at(self.inference_scale):
            return f"skipped (inference_scale {self.inference_scale})"
        return "on" if self._refines else "off"

    def inference_size(self, height: int, width: int) -> tuple[int, int]:
        """The (height, width) the network runs at for an input of ``height`` x ``width``."""
        return scaled_size(height, width, self.inference_scale)

    @torch.inference_mode()
    def predict_tensors(
        self, left: torch.Tensor, right: torch.Tensor, confidence: bool = False
    ) -> Prediction:
        """[1, 3, H, W] pair (float in [0, 1], or uint8) -> its Prediction at the input size;
        ``confidence`` as ``predict``'s."""
        if left.shape != right.shape:
            raise ValueError(
                f"left and right images differ in size: {tuple(left.shape[-2:])} vs "
                f"{tuple(right.shape[-2:])}"
            )
        h, w = left.shape[-2:]
        size = self.inference_size(h, w)
        refine = self._refines and self._config.refines_camera_grid_at(self.inference_scale)
        camera = (
            [_network_input(image) for image in (left, right)] if refine or size == (h, w) else []
        )
        network = (
            camera
            if size == (h, w)
            else [_network_input(resize_image(image, size)) for image in (left, right)]
        )
        weigh = bool(self._step_median) and self.step_median_weighting == "confidence"
        out = self.model(*network, *(camera if refine else []), confidence=confidence or weigh)
        disp = _disparity_at(out.disparity, (h, w))
        head = _to_input_size(out.confidence, (h, w)) if out.confidence is not None else None
        if self._step_median:
            reliability = head if weigh else None
            disp = weighted_median_at_steps(disp, left, self._step_median, reliability)
        conf = None
        if confidence:
            conf = head if head is not None else spread_confidence(disp[None, None])[0, 0]
        edge = _to_input_size(out.edge, (h, w)) if out.edge is not None else None
        return Prediction(disp, edge, conf)

    @overload
    def predict(
        self, left: np.ndarray, right: np.ndarray, confidence: Literal[False] = False
    ) -> tuple[np.ndarray, np.ndarray | None]: ...

    @overload
    def predict(
        self, left: np.ndarray, right: np.ndarray, confidence: Literal[True]
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]: ...

    def predict(self, left: np.ndarray, right: np.ndarray, confidence: bool = False):
        """Rectified pair (H x W x 3 RGB or H x W mono) -> float32 H x W disparity and edge maps
        and, with ``confidence``, a float32 H x W confidence in [0, 1]: higher is likelier to be
        within 1 px of the truth (``confidence_source`` says where it comes from)."""
        out = self.predict_tensors(_image_tensor(left), _image_tensor(right), confidence)
        disp, edge = out.disparity.numpy().astype(np.float32, copy=False), _numpy(out.edge)
        return (disp, edge, _numpy(out.confidence)) if confidence else (disp, edge)
