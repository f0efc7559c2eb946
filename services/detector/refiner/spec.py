"""What the refiner network is and what it outputs, without torch.

RefinerSpec is stored in the refiner's weights file and its ONNX export; RawRefinerOutput is the
numpy form of the network's four outputs, which both runtimes (torch_refiner.py, onnx_refiner.py)
return and refine.py decodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from fleetsight.common.settings import StrictModel

OUTPUT_STRIDE = 4
"""Crop pixels per heatmap cell."""


class RefinerSpec(StrictModel):
    """Everything needed to rebuild the refiner; stored in its weights file."""

    num_classes: int = Field(ge=1)
    num_keypoints: int = Field(ge=1)
    crop_size: int = Field(96, ge=32, description="crop side in pixels (a multiple of 16)")
    expand: float = Field(1.25, gt=1.0, description="crop side / the box's longer side")
    channels: tuple[int, int, int, int] = Field(
        (16, 32, 64, 128), description="encoder widths, strides 2-16"
    )

    @property
    def heatmap_size(self) -> int:
        return self.crop_size // OUTPUT_STRIDE


@dataclass(frozen=True)
class RawRefinerOutput:
    """numpy twin of network.RefinerOutput: heatmaps (B, K, H, W), offsets (B, K, 2, H, W),
    class logits (B, C), visibility logits (B, K)."""

    heatmaps: np.ndarray
    offsets: np.ndarray
    class_logits: np.ndarray
    visibility_logits: np.ndarray
