"""Box geometry in torch: pairwise IoU and the complete-IoU (CIoU) loss term."""

from __future__ import annotations

import math

import torch


def pairwise_box_iou(true_boxes: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """true (B, M, 4), predicted (B, N, 4), xyxy -> IoU (B, M, N)."""
    a = true_boxes[:, :, None, :]
    b = boxes[:, None, :, :]
    top_left = torch.maximum(a[..., :2], b[..., :2])
    bottom_right = torch.minimum(a[..., 2:], b[..., 2:])
    intersection = (bottom_right - top_left).clamp(min=0).prod(-1)
    area_a = (a[..., 2:] - a[..., :2]).clamp(min=0).prod(-1)
    area_b = (b[..., 2:] - b[..., :2]).clamp(min=0).prod(-1)
    return intersection / (area_a + area_b - intersection + 1e-9)


def complete_iou(predicted: torch.Tensor, target: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """CIoU (Zheng et al. 2020) of matched boxes (P, 4) xyxy -> (P,): IoU - centre, aspect terms."""
    top_left = torch.maximum(predicted[:, :2], target[:, :2])
    bottom_right = torch.minimum(predicted[:, 2:], target[:, 2:])
    intersection = (bottom_right - top_left).clamp(min=0).prod(-1)
    wh_p = (predicted[:, 2:] - predicted[:, :2]).clamp(min=eps)
    wh_t = (target[:, 2:] - target[:, :2]).clamp(min=eps)
    union = wh_p.prod(-1) + wh_t.prod(-1) - intersection + eps
    iou = intersection / union
    enclosing = torch.maximum(predicted[:, 2:], target[:, 2:]) - torch.minimum(
        predicted[:, :2], target[:, :2]
    )
    diagonal = enclosing.pow(2).sum(-1) + eps
    centre_distance = ((predicted[:, :2] + predicted[:, 2:]) - (target[:, :2] + target[:, 2:])).pow(
        2
    ).sum(-1) / 4
    v = (4 / math.pi**2) * (
        torch.atan(wh_t[:, 0] / wh_t[:, 1]) - torch.atan(wh_p[:, 0] / wh_p[:, 1])
    ).pow(2)
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (centre_distance / diagonal + v * alpha)
