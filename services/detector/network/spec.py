"""What a KeypointNet is, without torch: its spec (stored in the weights file) and width presets.

The ONNX backends read the spec from a model file's metadata to know the head's channel layout;
only network/model.py, which builds the torch modules from it, needs torch.
"""

from __future__ import annotations

from typing import TypedDict

from pydantic import Field

from fleetsight.common.settings import StrictModel

from .layout import HeadLayout

NANO_CHANNELS = (16, 32, 64, 128, 256)
"""YOLOv8-nano's stage widths; a spec's widths are `width` times these."""


class NetworkSpec(StrictModel):
    """Everything needed to rebuild the network; stored in the weights file."""

    num_classes: int = Field(ge=1)
    num_keypoints: int = Field(ge=1)
    embedding_dim: int = Field(64, ge=1)
    width: float = Field(0.5, gt=0.0, le=4.0, description="channel multiplier over YOLOv8-nano")
    repeats: tuple[int, int, int, int] = Field(
        (1, 1, 1, 1), description="C2f repeats at strides 4, 8, 16, 32"
    )

    @property
    def layout(self) -> HeadLayout:
        return HeadLayout(self.num_classes, self.num_keypoints, self.embedding_dim)

    def channels(self) -> tuple[int, ...]:
        return tuple(max(8, int(round(c * self.width / 8)) * 8) for c in NANO_CHANNELS)


class Preset(TypedDict):
    width: float
    repeats: tuple[int, int, int, int]


PRESETS: dict[str, Preset] = {
    "small": {"width": 0.5, "repeats": (1, 1, 1, 1)},
    "large": {"width": 1.0, "repeats": (1, 2, 2, 1)},
}
