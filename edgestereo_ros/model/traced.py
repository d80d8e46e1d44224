# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""TracedEdgeStereo: an EdgeStereo network run as frozen TorchScript graphs, one per input shape.

It computes what the eager network computes (within float tolerance) and is what
``StereoPredictor.from_pretrained`` runs by default: once traced, 5-10 % faster than eager
PyTorch on 2 cores at 640x480 (README, "Speed"); a new input size costs a trace on its first pair.
"""

from __future__ import annotations

import threading
import warnings

import torch
from torch import nn

from .edgestereo import EdgeStereo, StereoOutput

__all__ = ["TracedEdgeStereo", "PROFILING_RUNS"]

PROFILING_RUNS = 2  # TorchScript optimises a graph after it has seen it run


OUTPUT_FIELDS = ("disparity", "edge", "confidence")


class _TensorOutputs(nn.Module):
    """EdgeStereo returning the tensors of ``OUTPUT_FIELDS`` it gave (tracing takes tensors only);
    ``given`` names them, as seen on the last call."""

    def __init__(self, model: EdgeStereo, confidence: bool) -> None:
        super().__init__()
        self.model = model
        self.confidence = confidence
        self.given: tuple[str, ...] = ()

    def forward(
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor
    ) -> tuple[torch.Tensor, ...]:
        out = self.model(left, right, *camera, confidence=self.confidence)
        self.given = tuple(name for name in OUTPUT_FIELDS if getattr(out, name) is not None)
        return tuple(getattr(out, name) for name in self.given)


class TracedEdgeStereo(nn.Module):
    """``torch.jit.trace`` + ``torch.jit.freeze`` of an eval network, one graph per input shape.

    The first pair of a new shape is traced and run through the profiling executor's warm-up
    (a few eager runs longer); later pairs of that shape run the optimised frozen graph. Several
    threads may run it at once; one traces a new shape while the others wait for its graph.
    """

    def __init__(self, model: EdgeStereo) -> None:
        super().__init__()
        # submodules, so that the predictor's channels_last conversion reaches the weights
        self.plain = _TensorOutputs(model.eval(), confidence=False)
        self.with_confidence = _TensorOutputs(model, confidence=True)
        self.config = model.config
        self._graphs: dict[tuple, tuple[torch.jit.ScriptModule, tuple[str, ...]]] = {}
        self._tracing = threading.Lock()

    def _graph(
        self, confidence: bool, *inputs: torch.Tensor
    ) -> tuple[torch.jit.ScriptModule, tuple[str, ...]]:
        """The graph for these input shapes and ``confidence``, and the outputs it gives."""
        key = (confidence, *(tuple(t.shape) for t in inputs))
        if key not in self._graphs:
            with self._tracing:
                if key not in self._graphs:
                    net = self.with_confidence if confidence else self.plain
                    self._graphs[key] = self._trace(net, inputs)
        return self._graphs[key]

    @staticmethod
    def _trace(
        net: _TensorOutputs, inputs: tuple[torch.Tensor, ...]
    ) -> tuple[torch.jit.ScriptModule, tuple[str, ...]]:
        with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            # torch 2.13 deprecates TorchScript; it still runs
            warnings.simplefilter("ignore", DeprecationWarning)
            # normal tensors: tracing rejects inference tensors
            example = tuple(t.clone() for t in inputs)
            graph = torch.jit.freeze(torch.jit.trace(net, example, check_trace=False).eval())
            for _ in range(PROFILING_RUNS):
                graph(*example)
        return graph, net.given

    def forward(
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor, confidence=False
    ) -> StereoOutput:
        """As ``EdgeStereo.forward``; ``camera`` = (camera_left, camera_right) or nothing."""
        if left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3:
            raise ValueError(
                f"expected two [B, 3, H, W] tensors of one shape, got {tuple(left.shape)} and "
                f"{tuple(right.shape)}"
            )
        graph, given = self._graph(confidence, left, right, *camera)
        outputs = dict(zip(given, graph(left, right, *camera)))
        return StereoOutput(
            outputs["disparity"], outputs.get("edge"), confidence=outputs.get("confidence")
        )
