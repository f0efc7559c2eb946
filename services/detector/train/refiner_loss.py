"""Refiner losses: CenterNet's penalty-reduced focal loss on Gaussian heatmaps, L1 on the sub-cell
offsets at each keypoint's cell, BCE on keypoint visibility, cross-entropy on the class."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..refiner.network import RefinerOutput
from ..refiner.spec import OUTPUT_STRIDE
from .refiner_crops import CropBatch


@dataclass(frozen=True)
class RefinerLossWeights:
    heatmap: float = 1.0
    offset: float = 1.0
    visibility: float = 0.5
    classes: float = 0.5


def keypoint_cells(keypoints_px: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """keypoints (B, K, 2) crop px -> (cell (B, K, 2) long, clamped to the map; offset (B, K, 2) in
    [0, 1))."""
    scaled = keypoints_px / OUTPUT_STRIDE
    cell = scaled.floor().clamp(0, size - 1)
    return cell.long(), scaled - cell


def gaussian_targets(cells: torch.Tensor, size: int, sigma_cells: float = 1.0) -> torch.Tensor:
    """(B, K, H, W) Gaussian peaks of height 1 at each keypoint's cell."""
    grid = torch.arange(size, dtype=torch.float32)
    dx = (grid[None, None, None, :] - cells[..., 0, None, None].float()) ** 2
    dy = (grid[None, None, :, None] - cells[..., 1, None, None].float()) ** 2
    return torch.exp(-(dx + dy) / (2.0 * sigma_cells**2))


def focal_heatmap_loss(
    logits: torch.Tensor, targets: torch.Tensor, labelled: torch.Tensor
) -> torch.Tensor:
    """CenterNet focal loss over labelled keypoints' maps, normalised by the number of peaks."""
    probability = logits.sigmoid().clamp(1e-4, 1 - 1e-4)
    positive = targets > 0.999
    positive_loss = -((1 - probability) ** 2) * probability.log() * positive
    negative_loss = -((1 - targets) ** 4) * probability**2 * (1 - probability).log() * ~positive
    mask = labelled[:, :, None, None].float()
    return ((positive_loss + negative_loss) * mask).sum() / labelled.sum().clamp(min=1)


class RefinerLoss:
    def __init__(self, weights: RefinerLossWeights = RefinerLossWeights()) -> None:
        self.weights = weights

    def __call__(
        self, output: RefinerOutput, batch: CropBatch
    ) -> tuple[torch.Tensor, dict[str, float]]:
        size = output.heatmaps.shape[-1]
        cells, offsets = keypoint_cells(batch.keypoints, size)
        heatmap = focal_heatmap_loss(output.heatmaps, gaussian_targets(cells, size), batch.labelled)
        b, k = torch.meshgrid(
            torch.arange(cells.shape[0]), torch.arange(cells.shape[1]), indexing="ij"
        )
        predicted_offsets = output.offsets[b, k, :, cells[..., 1], cells[..., 0]]  # (B, K, 2)
        offset = (
            (predicted_offsets - offsets).abs().sum(-1) * batch.labelled
        ).sum() / batch.labelled.sum().clamp(min=1)
        terms = {
            "heatmap": heatmap,
            "offset": offset,
            "visibility": F.binary_cross_entropy_with_logits(
                output.visibility_logits, batch.visible.float()
            ),
            "classes": F.cross_entropy(output.class_logits, batch.classes),
        }
        total = sum(getattr(self.weights, name) * value for name, value in terms.items())
        return total, {name: float(value.detach()) for name, value in terms.items()}
