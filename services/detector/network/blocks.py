"""Building blocks of the YOLOv8 family: Conv-BN-SiLU, bottleneck, C2f and SPPF."""

from __future__ import annotations

import torch
from torch import nn


class ConvBnAct(nn.Module):
    """k×k convolution, batch norm, SiLU; 'same' padding, so only `stride` changes the size."""

    def __init__(
        self, in_channels: int, out_channels: int, kernel: int = 1, stride: int = 1
    ) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, kernel, stride, kernel // 2, bias=False)
        self.bn = nn.BatchNorm2d(out_channels, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y: torch.Tensor = self.act(self.bn(self.conv(x)))
        return y


class Bottleneck(nn.Module):
    """Two 3×3 convolutions with an optional residual connection."""

    def __init__(self, channels: int, shortcut: bool = True) -> None:
        super().__init__()
        self.first = ConvBnAct(channels, channels, 3)
        self.second = ConvBnAct(channels, channels, 3)
        self.shortcut = shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y: torch.Tensor = self.second(self.first(x))
        return x + y if self.shortcut else y


class C2f(nn.Module):
    """Cross-stage partial block, 2 convolutions (YOLOv8): split, chain bottlenecks, concat all."""

    def __init__(
        self, in_channels: int, out_channels: int, repeats: int = 1, shortcut: bool = True
    ) -> None:
        super().__init__()
        self.hidden = out_channels // 2
        self.stem = ConvBnAct(in_channels, 2 * self.hidden, 1)
        self.blocks = nn.ModuleList(Bottleneck(self.hidden, shortcut) for _ in range(repeats))
        self.fuse = ConvBnAct((2 + repeats) * self.hidden, out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        parts = list(self.stem(x).chunk(2, dim=1))
        for block in self.blocks:
            parts.append(block(parts[-1]))
        fused: torch.Tensor = self.fuse(torch.cat(parts, dim=1))
        return fused


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast: three chained 5×5 max-pools concatenated (growing field)."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        hidden = in_channels // 2
        self.reduce = ConvBnAct(in_channels, hidden, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)
        self.fuse = ConvBnAct(4 * hidden, out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.reduce(x)
        first = self.pool(x)
        second = self.pool(first)
        fused: torch.Tensor = self.fuse(torch.cat([x, first, second, self.pool(second)], dim=1))
        return fused
