"""What the head's output tensor means: channel layout and anchor points (numpy only, no torch).

The network outputs one tensor (B, N, D) per batch. Along N, anchors run over the pyramid levels
(stride 8, then 16, then 32), each level in row-major order. Along D the channels are

    [0:4]                 box distances left, top, right, bottom (raw; softplus × stride = pixels)
    [4:4+C]               class logits
    [4+C:4+C+3K]          per keypoint: dx, dy (raw; × stride = px off the anchor), visibility logit
    [4+C+3K:4+C+3K+E]     appearance embedding (raw; L2-normalised when decoded)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STRIDES: tuple[int, ...] = (8, 16, 32)


@dataclass(frozen=True)
class HeadLayout:
    """Channel counts of the head output: C classes, K keypoints, E embedding dimensions."""

    num_classes: int
    num_keypoints: int
    embedding_dim: int

    @property
    def box(self) -> slice:
        return slice(0, 4)

    @property
    def classes(self) -> slice:
        return slice(4, 4 + self.num_classes)

    @property
    def keypoints(self) -> slice:
        start = 4 + self.num_classes
        return slice(start, start + 3 * self.num_keypoints)

    @property
    def embedding(self) -> slice:
        start = 4 + self.num_classes + 3 * self.num_keypoints
        return slice(start, start + self.embedding_dim)

    @property
    def channels(self) -> int:
        return 4 + self.num_classes + 3 * self.num_keypoints + self.embedding_dim


def check_input_size(height: int, width: int) -> None:
    """Raise ValueError unless both sides are positive multiples of the largest stride (32)."""
    step = max(STRIDES)
    if height <= 0 or width <= 0 or height % step or width % step:
        raise ValueError(f"input size {height}x{width} must be positive multiples of {step}")


def anchor_points(
    height: int, width: int, strides: tuple[int, ...] = STRIDES
) -> tuple[np.ndarray, np.ndarray]:
    """Anchor centres (N, 2) x, y in input pixels and their strides (N,), in head-output order."""
    check_input_size(height, width)
    centres, steps = [], []
    for stride in strides:
        rows, cols = height // stride, width // stride
        ys, xs = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        centres.append(np.stack([(xs.ravel() + 0.5) * stride, (ys.ravel() + 0.5) * stride], axis=1))
        steps.append(np.full(rows * cols, float(stride)))
    return np.concatenate(centres).astype(np.float32), np.concatenate(steps).astype(np.float32)
