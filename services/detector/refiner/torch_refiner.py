"""The refiner's torch runtime: RefinerNet from its .pt weights file, CPU or CUDA."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from fleetsight.common.errors import ModelError
from fleetsight.robots.registry import RobotRegistry

from .model_file import load_refiner_file
from .spec import RawRefinerOutput


class TorchRefinerRuntime:
    def __init__(self, path: Path, registry: RobotRegistry, device: str = "cpu") -> None:
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ModelError(
                f"device {device!r} asked for, but this torch build sees no CUDA device"
            )
        self.path = path
        self.network, self.metadata = load_refiner_file(path, registry)
        self.device = torch.device(device)
        self.network.to(self.device)

    def forward(self, crops: np.ndarray) -> RawRefinerOutput:
        """crops (B, 3, S, S) float32 RGB [0, 1] -> the network's outputs as numpy."""
        with torch.inference_mode():
            output = self.network(torch.from_numpy(crops).to(self.device))
        return RawRefinerOutput(
            *(
                t.float().cpu().numpy()
                for t in (
                    output.heatmaps,
                    output.offsets,
                    output.class_logits,
                    output.visibility_logits,
                )
            )
        )
