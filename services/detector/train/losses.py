"""Training losses: class BCE, CIoU box loss, OKS keypoint loss, keypoint-visibility BCE, identity
loss.

Weights follow YOLOv8-pose (box 7.5, class 0.5, pose 12, keypoint objectness 1); an L1 keypoint term
(scaled by the box size) sharpens keypoints below what OKS resolves; the identity loss is a
supervised contrastive loss (Khosla et al. 2020) over foreground-anchor embeddings: anchors of the
same robot of the same sequence (across the batch's frames) are positives, every other robot is a
negative — look-alike robots must be told apart by what the image shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..network.layout import HeadLayout
from .assign import Assignment, TaskAlignedAssigner
from .batches import Batch
from .geometry import complete_iou


@dataclass(frozen=True)
class DecodedTorch:
    """boxes (B, N, 4) px, class logits (B, N, C), keypoints (B, N, K, 2) px, visibility logits (B,
    N, K), embeddings (B, N, E) unit length."""

    boxes: torch.Tensor
    class_logits: torch.Tensor
    keypoints: torch.Tensor
    visibility_logits: torch.Tensor
    embeddings: torch.Tensor


def decode_torch(
    raw: torch.Tensor, layout: HeadLayout, anchors: torch.Tensor, strides: torch.Tensor
) -> DecodedTorch:
    """The torch twin of network.decode.decode, for every anchor, differentiable."""
    steps = strides[None, :, None]
    distances = F.softplus(raw[..., layout.box]) * steps
    centres = anchors[None]
    boxes = torch.cat([centres - distances[..., :2], centres + distances[..., 2:]], dim=-1)
    keypoint_raw = raw[..., layout.keypoints].reshape(*raw.shape[:-1], layout.num_keypoints, 3)
    keypoints = centres[:, :, None, :] + keypoint_raw[..., :2] * steps[..., None]
    embeddings = F.normalize(raw[..., layout.embedding], dim=-1)
    return DecodedTorch(
        boxes, raw[..., layout.classes], keypoints, keypoint_raw[..., 2], embeddings
    )


@dataclass(frozen=True)
class LossWeights:
    box: float = 7.5
    classes: float = 0.5
    pose: float = 12.0
    visibility: float = 1.0
    identity: float = 0.5
    keypoint_l1: float = 2.0


class DetectionLoss:
    """Callable: (raw head (B, N, D), Batch) -> (total loss, {name: value})."""

    def __init__(
        self,
        layout: HeadLayout,
        anchors: torch.Tensor,
        strides: torch.Tensor,
        weights: LossWeights = LossWeights(),
        keypoint_sigma: float | None = None,
        identity_temperature: float = 0.1,
        identity_max_anchors: int = 512,
    ) -> None:
        self.layout, self.anchors, self.strides, self.weights = layout, anchors, strides, weights
        # One sigma for every keypoint (as Ultralytics does for non-COCO skeletons), but wider than
        # its 1/K: with 1/K the OKS gradient vanishes for keypoints a few pixels off, which a
        # CPU-hour of training cannot afford; the L1 term below keeps a constant pull for sub-pixel
        # precision.
        self.keypoint_sigma = keypoint_sigma if keypoint_sigma is not None else 0.08
        self.identity_temperature = identity_temperature
        self.identity_max_anchors = identity_max_anchors
        self.assigner = TaskAlignedAssigner()

    def __call__(self, raw: torch.Tensor, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        decoded = decode_torch(raw, self.layout, self.anchors, self.strides)
        assignment = self.assigner.assign(
            decoded.class_logits.detach().sigmoid(),
            decoded.boxes.detach(),
            self.anchors,
            batch.boxes,
            batch.classes,
            batch.valid,
        )
        normaliser = assignment.class_targets.sum().clamp(min=1.0)
        terms = {
            "classes": F.binary_cross_entropy_with_logits(
                decoded.class_logits, assignment.class_targets, reduction="sum"
            )
            / normaliser
        }
        foreground = assignment.foreground
        if foreground.any():
            terms.update(self._foreground_terms(decoded, assignment, batch, normaliser))
        else:
            zero = raw.sum() * 0.0
            terms.update(
                {
                    "box": zero,
                    "pose": zero,
                    "keypoint_l1": zero,
                    "visibility": zero,
                    "identity": zero,
                }
            )
        total = sum(getattr(self.weights, name) * value for name, value in terms.items())
        return total, {name: float(value.detach()) for name, value in terms.items()}

    def _foreground_terms(
        self, decoded: DecodedTorch, assignment: Assignment, batch: Batch, normaliser: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        image_index, anchor_index = assignment.foreground.nonzero(as_tuple=True)
        robot = assignment.robot_index[image_index, anchor_index]
        weight = assignment.class_targets[image_index, anchor_index].sum(-1)
        true_boxes = batch.boxes[image_index, robot]
        box = (
            (1.0 - complete_iou(decoded.boxes[image_index, anchor_index], true_boxes)) * weight
        ).sum() / normaliser
        true_keypoints = batch.keypoints[image_index, robot]
        visibility = batch.visibility[image_index, robot]
        predicted_keypoints = decoded.keypoints[image_index, anchor_index]
        pose = self._oks_loss(predicted_keypoints, true_keypoints, visibility, true_boxes)
        keypoint_l1 = self._scaled_l1(predicted_keypoints, true_keypoints, visibility, true_boxes)
        visible_target = (visibility == 2).float()
        keypoint_objectness = F.binary_cross_entropy_with_logits(
            decoded.visibility_logits[image_index, anchor_index], visible_target
        )
        identity = self._identity_loss(
            decoded.embeddings[image_index, anchor_index], batch.instance[image_index, robot]
        )
        return {
            "box": box,
            "pose": pose,
            "keypoint_l1": keypoint_l1,
            "visibility": keypoint_objectness,
            "identity": identity,
        }

    def _oks_loss(
        self,
        predicted: torch.Tensor,
        target: torch.Tensor,
        visibility: torch.Tensor,
        boxes: torch.Tensor,
    ) -> torch.Tensor:
        """1 - OKS per labelled keypoint (in the image, visible or occluded), YOLOv8-pose's form."""
        labelled = (visibility > 0).float()
        squared_distance = (predicted - target).pow(2).sum(-1)
        area = (boxes[:, 2:] - boxes[:, :2]).prod(-1, keepdim=True).clamp(min=1.0)
        error = squared_distance / ((2 * self.keypoint_sigma) ** 2 * area * 2)
        balance = labelled.numel() / labelled.sum().clamp(min=1.0)
        return balance * ((1 - torch.exp(-error)) * labelled).mean()

    @staticmethod
    def _scaled_l1(
        predicted: torch.Tensor, target: torch.Tensor, visibility: torch.Tensor, boxes: torch.Tensor
    ) -> torch.Tensor:
        """Mean |dx| + |dy| of labelled keypoints in units of the box size (sqrt of its area)."""
        labelled = (visibility > 0).float()
        scale = (boxes[:, 2:] - boxes[:, :2]).prod(-1).clamp(min=1.0).sqrt()[:, None]
        error = (predicted - target).abs().sum(-1) / scale
        return (error * labelled).sum() / labelled.sum().clamp(min=1.0)

    def _identity_loss(self, embeddings: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        if len(labels) > self.identity_max_anchors:
            pick = torch.randperm(len(labels))[: self.identity_max_anchors]
            embeddings, labels = embeddings[pick], labels[pick]
        similarity = embeddings @ embeddings.T / self.identity_temperature
        eye = torch.eye(len(labels), dtype=torch.bool)
        positives = (labels[:, None] == labels[None, :]) & ~eye
        has_positive = positives.any(dim=1)
        if not has_positive.any() or (labels[:, None] != labels[None, :]).sum() == 0:
            return embeddings.sum() * 0.0
        log_probability = similarity - torch.logsumexp(
            similarity.masked_fill(eye, -1e9), dim=1, keepdim=True
        )
        mean_positive = (log_probability * positives).sum(1) / positives.sum(1).clamp(min=1)
        return -mean_positive[has_positive].mean()
