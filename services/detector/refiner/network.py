"""The refiner network: a small encoder–decoder over one S×S robot crop (top-down pose estimation).

Encoder: stride-2 Conv-BN-SiLU stages with C2f blocks down to S/16, where every cell sees the whole
robot (which side the orange bumper is on decides which wheel is front-left). Decoder: upsample and
fuse with the skip features back to stride 4. Outputs per keypoint a heatmap logit map and a
sub-cell offset map at stride 4, and from the pooled encoder features the class logits and one
visibility logit per keypoint. Heatmaps localise far more sample-efficiently than regressing 44
numbers from one anchor (measured: docs/detector.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..network.blocks import C2f, ConvBnAct
from .spec import RefinerSpec


@dataclass(frozen=True)
class RefinerOutput:
    """heatmap logits (B, K, H, W), offsets (B, K, 2, H, W) in cells (x, y), class logits (B, C),
    visibility logits (B, K); H = W = crop_size / 4."""

    heatmaps: torch.Tensor
    offsets: torch.Tensor
    class_logits: torch.Tensor
    visibility_logits: torch.Tensor


class RefinerNet(nn.Module):
    """crops (B, 3, S, S) float RGB in [0, 1] -> RefinerOutput."""

    def __init__(self, spec: RefinerSpec) -> None:
        super().__init__()
        if spec.crop_size % 16:
            raise ValueError(f"crop_size {spec.crop_size} is not a multiple of 16")
        self.spec = spec
        c2, c4, c8, c16 = spec.channels
        k = spec.num_keypoints
        self.stem = ConvBnAct(3, c2, 3, 2)
        self.down4 = nn.Sequential(ConvBnAct(c2, c4, 3, 2), C2f(c4, c4, 1))
        self.down8 = nn.Sequential(ConvBnAct(c4, c8, 3, 2), C2f(c8, c8, 1))
        self.down16 = nn.Sequential(ConvBnAct(c8, c16, 3, 2), C2f(c16, c16, 2))
        self.up8 = C2f(c16 + c8, c8, 1, shortcut=False)
        self.up4 = C2f(c8 + c4, c4, 1, shortcut=False)
        self.fuse4 = ConvBnAct(c4, c4, 3)
        self.heatmap = nn.Conv2d(c4, k, 1)
        self.offset = nn.Conv2d(c4, 2 * k, 1)
        self.global_head = nn.Linear(c16, spec.num_classes + k)
        assert self.heatmap.bias is not None  # Conv2d has one unless bias=False
        nn.init.constant_(
            self.heatmap.bias, -math.log(99.0)
        )  # ~1 % at the start: a calm focal loss

    def forward(self, crops: torch.Tensor) -> RefinerOutput:
        s2 = self.stem(crops)
        s4 = self.down4(s2)
        s8 = self.down8(s4)
        s16 = self.down16(s8)
        u8 = self.up8(torch.cat([F.interpolate(s16, scale_factor=2.0, mode="nearest"), s8], 1))
        u4 = self.up4(torch.cat([F.interpolate(u8, scale_factor=2.0, mode="nearest"), s4], 1))
        u2 = self.fuse4(u4)
        batch, _, height, width = u2.shape
        pooled = self.global_head(s16.mean(dim=(2, 3)))
        k = self.spec.num_keypoints
        return RefinerOutput(
            self.heatmap(u2),
            self.offset(u2).view(batch, k, 2, height, width),
            pooled[:, : self.spec.num_classes],
            pooled[:, self.spec.num_classes :],
        )
