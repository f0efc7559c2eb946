"""Task-aligned assignment (TOOD / YOLOv8): which anchors learn which robot.

For each robot, among anchors whose centre lies inside its box, take the `top_k` with the highest
alignment t = score^α · IoU^β (score: predicted probability of the robot's class; IoU: predicted box
against the true box). An anchor claimed by several robots keeps the one its box overlaps most.
Class targets are soft: t rescaled so each robot's best anchor gets that anchor's IoU.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .geometry import pairwise_box_iou


@dataclass
class Assignment:
    """foreground (B, N) bool; robot index per anchor (B, N) int (valid where foreground);
    class targets (B, N, C) soft scores."""

    foreground: torch.Tensor
    robot_index: torch.Tensor
    class_targets: torch.Tensor


@dataclass(frozen=True)
class TaskAlignedAssigner:
    top_k: int = 10
    alpha: float = 0.5
    beta: float = 6.0

    @torch.no_grad()
    def assign(
        self,
        scores: torch.Tensor,
        boxes: torch.Tensor,
        anchors: torch.Tensor,
        true_boxes: torch.Tensor,
        true_classes: torch.Tensor,
        valid: torch.Tensor,
    ) -> Assignment:
        """scores (B, N, C) probabilities; boxes (B, N, 4) px; anchors (N, 2) px; true_* (B, M,
        ...); valid (B, M)."""
        batch, anchors_count, classes = scores.shape
        if true_boxes.shape[1] == 0 or not valid.any():
            return Assignment(
                torch.zeros(batch, anchors_count, dtype=torch.bool),
                torch.zeros(batch, anchors_count, dtype=torch.long),
                torch.zeros_like(scores),
            )
        inside = self._centres_inside(anchors, true_boxes) & valid[:, :, None]
        overlaps = pairwise_box_iou(true_boxes, boxes).clamp(min=0) * inside
        class_scores = torch.gather(
            scores.transpose(1, 2), 1, true_classes[:, :, None].expand(-1, -1, anchors_count)
        )
        alignment = class_scores.pow(self.alpha) * overlaps.pow(self.beta) * inside
        candidates = self._top_k(alignment, inside)
        candidates = self._resolve_conflicts(candidates, overlaps)
        foreground = candidates.any(dim=1)
        robot_index = candidates.float().argmax(dim=1)
        alignment = alignment * candidates
        best_alignment = alignment.amax(dim=2, keepdim=True)
        best_overlap = (overlaps * candidates).amax(dim=2, keepdim=True)
        normalised = (alignment * best_overlap / (best_alignment + 1e-9)).amax(dim=1)  # (B, N)
        assigned_class = torch.gather(true_classes, 1, robot_index)
        class_targets = torch.zeros_like(scores)
        class_targets.scatter_(2, assigned_class[:, :, None], normalised[:, :, None])
        class_targets = class_targets * foreground[:, :, None]
        return Assignment(foreground, robot_index, class_targets)

    @staticmethod
    def _centres_inside(anchors: torch.Tensor, true_boxes: torch.Tensor) -> torch.Tensor:
        """(B, M, N) bool: anchor centre strictly inside the true box."""
        x, y = anchors[:, 0], anchors[:, 1]
        b = true_boxes[:, :, None, :]
        return (x > b[..., 0]) & (x < b[..., 2]) & (y > b[..., 1]) & (y < b[..., 3])

    def _top_k(self, alignment: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
        k = min(self.top_k, alignment.shape[2])
        # A tiny centre-inside bonus, so robots with all-zero alignment (start of training) still
        # get anchors.
        ranked = alignment + inside * 1e-9
        top = ranked.topk(k, dim=2).indices
        chosen = torch.zeros_like(inside)
        chosen.scatter_(2, top, True)
        return chosen & inside

    @staticmethod
    def _resolve_conflicts(candidates: torch.Tensor, overlaps: torch.Tensor) -> torch.Tensor:
        claimed = candidates.sum(dim=1, keepdim=True) > 1
        best = (overlaps * candidates).argmax(dim=1, keepdim=True)
        only_best = torch.zeros_like(candidates).scatter_(1, best, True)
        return torch.where(claimed, only_best & candidates, candidates)
