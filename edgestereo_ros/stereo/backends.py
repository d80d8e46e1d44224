# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""Ways to execute one EdgeStereo network; each gives a module a StereoPredictor can run.

Every backend computes what the eager network computes (within float tolerance); they
differ only in how torch executes it. ``make_predictor(name, model, ...)`` is the one entry.
The traced wrapper lives in ``model/traced.py`` (``from_pretrained``'s default); this module
adds ``torch.compile`` and the by-name registry the node, the bag tool and the benchmark use.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import torch
from torch import nn

from ..model import EdgeStereo, StereoOutput, StereoPredictor
from ..model.traced import TracedEdgeStereo

__all__ = [
    "Backend",
    "BACKENDS",
    "NODE_BACKENDS",
    "TracedEdgeStereo",
    "CompiledEdgeStereo",
    "make_predictor",
    "load_predictor",
]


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
        self, left: torch.Tensor, right: torch.Tensor, *camera: torch.Tensor, confidence=False
    ) -> StereoOutput:
        return self._forward(left, right, *camera, confidence=confidence)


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
    num_threads: int | None = None,
    inference_scale: float | None = None,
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
    weights: str | None = None,
    num_threads: int | None = None,
    inference_scale: float | None = None,
) -> StereoPredictor:
    """The weights of ``StereoPredictor.from_pretrained`` (``weights`` None = the shipped default)
    run through ``backend``, any of ``BACKENDS``."""
    loaded = StereoPredictor.from_pretrained(
        weights, num_threads=num_threads, inference_scale=inference_scale, backend="eager"
    )
    return make_predictor(
        backend, loaded.model, inference_scale=loaded.inference_scale, source=loaded.source
    )
