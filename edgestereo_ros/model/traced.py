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


class _TensorOutputs(nn.Module):
    """EdgeStereo returning (disparity, edge) or (disparity,): tensors only, as tracing needs."""

    def __init__(self, model: EdgeStereo) -> None:
        super().__init__()
        self.model = model

    def forward(
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor
    ) -> tuple[torch.Tensor, ...]:
        out = self.model(left, right, *camera)
        return (out.disparity,) if out.edge is None else (out.disparity, out.edge)


class TracedEdgeStereo(nn.Module):
    """``torch.jit.trace`` + ``torch.jit.freeze`` of an eval network, one graph per input shape.

    The first pair of a new shape is traced and run through the profiling executor's warm-up
    (a few eager runs longer); later pairs of that shape run the optimised frozen graph. Several
    threads may run it at once; one traces a new shape while the others wait for its graph.
    """

    def __init__(self, model: EdgeStereo) -> None:
        super().__init__()
        self.net = _TensorOutputs(model.eval())
        self.config = model.config
        self._graphs: dict[tuple[tuple[int, ...], ...], torch.jit.ScriptModule] = {}
        self._tracing = threading.Lock()

    def _graph(self, *inputs: torch.Tensor) -> torch.jit.ScriptModule:
        key = tuple(tuple(t.shape) for t in inputs)
        if key not in self._graphs:
            with self._tracing:
                if key not in self._graphs:
                    self._graphs[key] = self._trace(inputs)
        return self._graphs[key]

    def _trace(self, inputs: tuple[torch.Tensor, ...]) -> torch.jit.ScriptModule:
        with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            # torch 2.13 deprecates TorchScript; it still runs
            warnings.simplefilter("ignore", DeprecationWarning)
            # normal tensors: tracing rejects inference tensors
            example = tuple(t.clone() for t in inputs)
            graph = torch.jit.freeze(torch.jit.trace(self.net, example, check_trace=False).eval())
            for _ in range(PROFILING_RUNS):
                graph(*example)
        return graph

    def forward(
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor
    ) -> StereoOutput:
        """As ``EdgeStereo.forward``; ``camera`` = (camera_left, camera_right) or nothing."""
        if left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3:
            raise ValueError(
                f"expected two [B, 3, H, W] tensors of one shape, got {tuple(left.shape)} and "
                f"{tuple(right.shape)}"
            )
        outputs = self._graph(left, right, *camera)(left, right, *camera)
        return StereoOutput(outputs[0], outputs[1] if len(outputs) > 1 else None)
