"""The backend interface: a model's forward pass and how to read its raw output.

A backend takes a letterboxed float batch (B, 3, H, W) and returns its raw head tensor; `decode`
turns one image's raw rows into candidates in input pixels. The default `decode` reads our
KeypointNet layout (network/layout.py); a backend for another layout (e.g. Ultralytics pose ONNX)
overrides it. Everything else (letterbox, Soft-NMS, inverse mapping) lives in `Detector`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from functools import cached_property
from pathlib import Path

import numpy as np

from ..model_metadata import ModelMetadata
from ..network.decode import Candidates, decode
from ..network.layout import anchor_points


class Backend(ABC):
    """One loaded model. Subclasses set `weights_path` (the model file) and `metadata` (class and
    keypoint names, input size, network spec)."""

    name: str = "backend"
    weights_path: Path
    metadata: ModelMetadata
    head_keypoints: bool = True
    """False after set_head_keypoints(False) took: the raw keypoint channels are zeros."""

    @property
    def input_size(self) -> tuple[int, int]:
        """(height, width) of the network input, pixels."""
        return self.metadata.input_height, self.metadata.input_width

    @abstractmethod
    def forward(self, batch: np.ndarray) -> np.ndarray:
        """batch (B, 3, H, W) float32 RGB in [0, 1] -> raw head output (B, N, D) float32."""

    def set_head_keypoints(self, needed: bool) -> bool:
        """needed False: stop computing the one-stage head's keypoints (their raw channels become
        zeros) where the model allows it; returns whether they are computed now. The Detector sets
        it (False when the keypoint refiner replaces them), so a backend serves one Detector at a
        time."""
        return True

    def decode(self, raw: np.ndarray, score_threshold: float) -> Candidates:
        """One image's raw output (N, D) -> candidates (input pixels) scoring >= score_threshold."""
        anchors, strides = self.anchors
        return decode(raw, self.metadata.network.layout, anchors, strides, score_threshold)

    @cached_property
    def anchors(self) -> tuple[np.ndarray, np.ndarray]:
        """Anchor centres (N, 2) px and strides (N,) px of this backend's input size."""
        return anchor_points(*self.input_size)
