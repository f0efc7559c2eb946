"""The keypoint network: C2f backbone, PAN-FPN neck, decoupled anchor-free head (YOLOv8-pose ideas).

Widths are a multiple of YOLOv8-nano's (16, 32, 64, 128, 256); `width=1.0, repeats=(1, 2, 2, 1)`
is nano-sized ("large" here), the default is narrower for a CPU budget (docs/detector.md gives the
measurements behind it). forward() returns the raw head tensor (B, N, D) described in layout.py.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .blocks import SPPF, C2f, ConvBnAct
from .layout import STRIDES
from .spec import NetworkSpec


class Backbone(nn.Module):
    """Five stride-2 stages; returns the stride 8, 16, 32 feature maps."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        c = spec.channels()
        r = spec.repeats
        self.stem = nn.Sequential(
            ConvBnAct(3, c[0], 3, 2), ConvBnAct(c[0], c[1], 3, 2), C2f(c[1], c[1], r[0])
        )
        self.stage8 = nn.Sequential(ConvBnAct(c[1], c[2], 3, 2), C2f(c[2], c[2], r[1]))
        self.stage16 = nn.Sequential(ConvBnAct(c[2], c[3], 3, 2), C2f(c[3], c[3], r[2]))
        self.stage32 = nn.Sequential(
            ConvBnAct(c[3], c[4], 3, 2), C2f(c[4], c[4], r[3]), SPPF(c[4], c[4])
        )

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        p8 = self.stage8(self.stem(x))
        p16 = self.stage16(p8)
        return p8, p16, self.stage32(p16)


class Neck(nn.Module):
    """PAN-FPN: top-down upsample-and-fuse, then bottom-up downsample-and-fuse (YOLOv8's neck)."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        c = spec.channels()
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.top_down16 = C2f(c[4] + c[3], c[3], 1, shortcut=False)
        self.top_down8 = C2f(c[3] + c[2], c[2], 1, shortcut=False)
        self.down8 = ConvBnAct(c[2], c[2], 3, 2)
        self.bottom_up16 = C2f(c[2] + c[3], c[3], 1, shortcut=False)
        self.down16 = ConvBnAct(c[3], c[3], 3, 2)
        self.bottom_up32 = C2f(c[3] + c[4], c[4], 1, shortcut=False)

    def forward(
        self, p8: torch.Tensor, p16: torch.Tensor, p32: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        t16 = self.top_down16(torch.cat([self.up(p32), p16], 1))
        n8 = self.top_down8(torch.cat([self.up(t16), p8], 1))
        n16 = self.bottom_up16(torch.cat([self.down8(n8), t16], 1))
        n32 = self.bottom_up32(torch.cat([self.down16(n16), p32], 1))
        return n8, n16, n32


def _branch(in_channels: int, hidden: int, out_channels: int, depth: int = 2) -> nn.Sequential:
    layers: list[nn.Module] = [ConvBnAct(in_channels, hidden, 3)]
    layers += [ConvBnAct(hidden, hidden, 3) for _ in range(depth - 1)]
    layers.append(nn.Conv2d(hidden, out_channels, 1))
    return nn.Sequential(*layers)


def _output_bias(branch: nn.Module) -> torch.Tensor:
    """The bias of a branch's final 1x1 convolution (_branch gives it one)."""
    final = list(branch.children())[-1]
    assert isinstance(final, nn.Conv2d) and final.bias is not None
    return final.bias


class Head(nn.Module):
    """Decoupled anchor-free head: box, class, keypoint and embedding branches per level."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        c = spec.channels()
        level_channels = (c[2], c[3], c[4])
        self.layout = spec.layout
        k3 = 3 * spec.num_keypoints
        box_hidden = max(16, c[2] // 2)
        class_hidden = max(c[2], spec.num_classes)
        keypoint_hidden = max(c[2], k3 // 2)
        embed_hidden = max(c[2], spec.embedding_dim // 2)
        self.box = nn.ModuleList(_branch(ch, box_hidden, 4) for ch in level_channels)
        self.classes = nn.ModuleList(
            _branch(ch, class_hidden, spec.num_classes) for ch in level_channels
        )
        self.keypoints = nn.ModuleList(_branch(ch, keypoint_hidden, k3) for ch in level_channels)
        self.embedding = nn.ModuleList(
            _branch(ch, embed_hidden, spec.embedding_dim, depth=1) for ch in level_channels
        )
        self._initialise_biases()

    def _initialise_biases(self) -> None:
        # Start with ~1 % class probability so the class loss does not swamp early training.
        for branch in self.classes:
            nn.init.constant_(_output_bias(branch), -math.log(99.0))
        for branch in self.keypoints:
            nn.init.zeros_(_output_bias(branch))
        for branch in self.box:
            nn.init.constant_(_output_bias(branch), 1.0)

    def forward(self, levels: tuple[torch.Tensor, ...], keypoints: bool = True) -> torch.Tensor:
        """keypoints False: the keypoint channels are zeros and their branch does not run (behind
        the keypoint refiner, which replaces them; its cost: docs/detector.md, "Speed")."""
        outputs = []
        for index, features in enumerate(levels):
            if keypoints:
                keypoint_part = self.keypoints[index](features)
            else:
                batch, _, height, width = features.shape
                keypoint_part = features.new_zeros(
                    (batch, 3 * self.layout.num_keypoints, height, width)
                )
            parts = [
                self.box[index](features),
                self.classes[index](features),
                keypoint_part,
                self.embedding[index](features),
            ]
            level = torch.cat(parts, dim=1)
            outputs.append(level.flatten(2))
        return torch.cat(outputs, dim=2).transpose(1, 2)


class KeypointNet(nn.Module):
    """images (B, 3, H, W) float in [0, 1], RGB, H and W multiples of 32 -> raw head (B, N, D)."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.spec = spec
        self.backbone = Backbone(spec)
        self.neck = Neck(spec)
        self.head = Head(spec)
        self.strides = STRIDES

    def forward(self, images: torch.Tensor, head_keypoints: bool = True) -> torch.Tensor:
        """head_keypoints False: keypoint channels zero, their branch skipped (Head.forward)."""
        raw: torch.Tensor = self.head(self.neck(*self.backbone(images)), keypoints=head_keypoints)
        return raw
