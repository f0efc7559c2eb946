"""Torch backend: runs KeypointNet from a weights file on CPU or CUDA."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from fleetsight.common.errors import ModelError
from fleetsight.robots.registry import RobotRegistry, load_registry

from ..model_file import load_model_file
from ..model_metadata import DEFAULT_WEIGHTS_PATH
from .base import Backend


class TorchBackend(Backend):
    """`threads` sets torch's intra-op thread count, process-wide (None: leave it alone)."""

    name = "torch"

    def __init__(
        self,
        weights_path: str | Path | None = None,
        registry: RobotRegistry | None = None,
        device: str = "cpu",
        threads: int | None = None,
    ) -> None:
        self.weights_path = Path(weights_path) if weights_path is not None else DEFAULT_WEIGHTS_PATH
        if device.startswith("cuda") and not torch.cuda.is_available():
            raise ModelError(
                f"device {device!r} asked for, but this torch build sees no CUDA device"
            )
        if device != "cpu" and not device.startswith("cuda"):
            raise ModelError(f"unknown device {device!r}; use cpu or cuda[:N]")
        if threads is not None:
            torch.set_num_threads(int(threads))
        self.network, self.metadata = load_model_file(
            self.weights_path, registry or load_registry()
        )
        self.device = torch.device(device)
        self.network.to(self.device)

    def set_head_keypoints(self, needed: bool) -> bool:
        self.head_keypoints = needed
        return needed

    def forward(self, batch: np.ndarray) -> np.ndarray:
        expected = (3, *self.input_size)
        if batch.ndim != 4 or tuple(batch.shape[1:]) != expected:
            raise ValueError(
                f"batch shape {batch.shape} does not match (B, {expected[0]}, {expected[1]}, "
                f"{expected[2]})"
            )
        with torch.inference_mode():
            images = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32)).to(self.device)
            raw = self.network(images, head_keypoints=self.head_keypoints)
        output: np.ndarray = raw.float().cpu().numpy()
        return output
