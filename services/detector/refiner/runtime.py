"""The refiner's runtime, injected into KeypointRefiner: what it must do, and the factory.

A runtime runs the refiner network on a batch of crops and says what it was trained for; the
torch one (torch_refiner.py, the .pt weights) and the ONNX Runtime one (onnx_refiner.py, their
export) are interchangeable. `open_refiner_runtime` imports only the one a file asks for, so a
detector served by ONNX Runtime never imports torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from fleetsight.robots.registry import RobotRegistry

from .metadata import RefinerMetadata
from .spec import RawRefinerOutput


class RefinerRuntime(Protocol):
    """path: the model file it runs; metadata: its classes, keypoints and RefinerSpec."""

    @property
    def path(self) -> Path: ...

    @property
    def metadata(self) -> RefinerMetadata: ...

    def forward(self, crops: np.ndarray) -> RawRefinerOutput:
        """crops (B, 3, S, S) float32 RGB [0, 1] -> the network's four outputs, in crop order."""
        ...


def open_refiner_runtime(
    path: Path, registry: RobotRegistry, device: str = "cpu", threads: int | None = None
) -> RefinerRuntime:
    """The runtime for `path` by its suffix: `.onnx` under ONNX Runtime (CPU, `threads`), anything
    else as torch weights on `device`; a missing or mismatched file raises ModelError here."""
    if path.suffix == ".onnx":
        from .onnx_refiner import OnnxRefinerRuntime

        return OnnxRefinerRuntime(path, registry, threads)
    from .torch_refiner import TorchRefinerRuntime

    return TorchRefinerRuntime(path, registry, device)
