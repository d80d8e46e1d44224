"""Ways to execute one EdgeStereo network; each gives a module a StereoPredictor can run.

Every backend computes what the eager network computes (within float tolerance); they
differ only in how torch executes it. ``make_predictor(name, model, ...)`` is the one entry.
"""

from __future__ import annotations

import threading
import warnings
from typing import Callable, NamedTuple, Optional

import torch
from torch import nn

from .model import EdgeStereo, StereoOutput, StereoPredictor

__all__ = [
    "Backend",
    "BACKENDS",
    "NODE_BACKENDS",
    "TracedEdgeStereo",
    "CompiledEdgeStereo",
    "make_predictor",
    "load_predictor",
]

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
        self._graphs: dict[tuple[int, ...], torch.jit.ScriptModule] = {}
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


class CompiledEdgeStereo(nn.Module):
    """``torch.compile`` (inductor, static shapes) of an eval network.

    Each new input shape compiles on its first pair: minutes on two cores, and it needs a C++
    compiler. Later pairs run the generated kernels.
    """

    def __init__(self, model: EdgeStereo) -> None:
        super().__init__()
        self.net = model.eval()
        self.config = model.config
        self._forward = torch.compile(self.net.forward, dynamic=False)

    def forward(
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor
    ) -> StereoOutput:
        return self._forward(left, right, *camera)


class Backend(NamedTuple):
    description: str
    wrap: Callable[[EdgeStereo], nn.Module]


BACKENDS: dict[str, Backend] = {
    "eager": Backend(
        "StereoPredictor as is: eager PyTorch, channels_last, inference_mode", lambda model: model
    ),
    "trace": Backend(
        "torch.jit.trace + freeze, one graph per input size (traced on first use)", TracedEdgeStereo
    ),
    "compile": Backend(
        "torch.compile (inductor), one compilation per input size (minutes on first use)",
        CompiledEdgeStereo,
    ),
}


def make_predictor(
    backend: str,
    model: EdgeStereo,
    num_threads: Optional[int] = None,
    inference_scale: Optional[float] = None,
    source: str = "",
) -> StereoPredictor:
    """A StereoPredictor running ``model`` through the named backend."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    return StereoPredictor(
        BACKENDS[backend].wrap(model.eval()),
        num_threads=num_threads,
        inference_scale=inference_scale,
        source=source,
    )


# what the node offers: torch.compile needs minutes and a C++ compiler per size
NODE_BACKENDS = ("trace", "eager")


def load_predictor(
    backend: str,
    weights: Optional[str] = None,
    num_threads: Optional[int] = None,
    inference_scale: Optional[float] = None,
) -> StereoPredictor:
    """``StereoPredictor.from_pretrained`` (``weights`` None = the shipped default)
    run through ``backend``."""
    loaded = StereoPredictor.from_pretrained(
        weights, num_threads=num_threads, inference_scale=inference_scale
    )
    return make_predictor(
        backend, loaded.model, inference_scale=loaded.inference_scale, source=loaded.source
    )
