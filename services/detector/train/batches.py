"""Training batches from a pool of rendered sequences: random affine + colour jitter, padded
targets.

Rendering is slower than a training step (docs/detector.md, "Training"), so recent
sequences are kept in a pool and each frame is reused a few times under a fresh augmentation.
A batch takes `frames_per_sequence` frames from each of a few sequences, so the same robots appear
in several images of the batch (positives for the identity loss).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..network.letterbox import letterbox_transform
from ..network.resample import PAD_VALUE
from .scenes import RenderedFrame, RenderedSequence

_MIN_BOX_SIDE_PX = 3.0


@dataclass
class Batch:
    """images (B, 3, H, W) float [0, 1] RGB; targets padded to M per image: boxes (B, M, 4) xyxy
    input px, classes (B, M) int, keypoints (B, M, K, 2) px, visibility (B, M, K) int (2/1/0),
    instance (B, M) int (unique per robot and sequence within the batch), valid (B, M) bool."""

    images: torch.Tensor
    boxes: torch.Tensor
    classes: torch.Tensor
    keypoints: torch.Tensor
    visibility: torch.Tensor
    instance: torch.Tensor
    valid: torch.Tensor


class SequencePool:
    def __init__(self, capacity: int) -> None:
        self._sequences: deque[RenderedSequence] = deque(maxlen=capacity)

    def add(self, sequence: RenderedSequence) -> None:
        self._sequences.append(sequence)

    def __len__(self) -> int:
        return len(self._sequences)

    def sample(
        self, rng: np.random.Generator, sequences: int, frames: int
    ) -> list[tuple[int, RenderedFrame]]:
        """(sequence slot in this batch, frame) pairs: `sequences` distinct sequences × `frames`
        frames each."""
        chosen = rng.choice(
            len(self._sequences), size=min(sequences, len(self._sequences)), replace=False
        )
        picked = []
        for slot, index in enumerate(chosen):
            available = self._sequences[int(index)].frames
            for f in rng.choice(len(available), size=min(frames, len(available)), replace=False):
                picked.append((slot, available[int(f)]))
        return picked


def _augmentation_matrix(
    rng: np.random.Generator,
    source_hw: tuple[int, int],
    input_hw: tuple[int, int],
    strength: float,
    crop_hw: tuple[int, int],
) -> np.ndarray:
    """2×3 affine: letterbox into input_hw, a random zoom and shift (no rotation, so boxes stay
    tight), then a random crop_hw window of that (the network is fully convolutional: a crop keeps
    the pixel scale the network sees at inference and costs proportionally less to train on)."""
    base = letterbox_transform(*source_hw, *input_hw)
    zoom = float(np.exp(rng.uniform(-0.3, 0.3) * strength))
    shift = rng.uniform(-0.15, 0.15, size=2) * np.array(input_hw[::-1]) * strength
    centre = np.array(input_hw[::-1], dtype=np.float64) / 2.0
    scale = base.scale * zoom
    offset = (np.array([base.pad_x, base.pad_y]) - centre) * zoom + centre + shift
    crop_origin = np.array(
        [
            rng.integers(0, input_hw[1] - crop_hw[1] + 1),
            rng.integers(0, input_hw[0] - crop_hw[0] + 1),
        ]
    )
    offset = offset - crop_origin
    return np.array([[scale, 0.0, offset[0]], [0.0, scale, offset[1]]])


def colour_jitter(rng: np.random.Generator, image: np.ndarray, strength: float) -> np.ndarray:
    gain = 1.0 + rng.uniform(-0.35, 0.35, size=3) * strength  # per channel: white balance
    contrast = 1.0 + rng.uniform(-0.3, 0.3) * strength
    brightness = rng.uniform(-25, 25) * strength
    mean = image.mean()
    out = (image.astype(np.float32) - mean) * contrast + mean + brightness
    jittered: np.ndarray = np.clip(out * gain, 0, 255).astype(np.uint8)
    return jittered


def _augment_frame(
    rng: np.random.Generator,
    frame: RenderedFrame,
    input_hw: tuple[int, int],
    strength: float,
    crop_hw: tuple[int, int],
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    matrix = _augmentation_matrix(rng, frame.image_bgr.shape[:2], input_hw, strength, crop_hw)
    input_hw = crop_hw
    # Bilinear (warpAffine has no area mode: the INTER_AREA these weights were trained with was
    # bilinear).
    image = cv2.warpAffine(
        frame.image_bgr,
        matrix,
        input_hw[::-1],
        flags=cv2.INTER_LINEAR,
        borderValue=(PAD_VALUE,) * 3,
    )
    image = colour_jitter(rng, image, strength)
    scale, offset = matrix[0, 0], matrix[:, 2]
    boxes = frame.boxes_xyxy.reshape(-1, 2, 2) * scale + offset
    boxes = boxes.reshape(-1, 4)
    boxes[:, 0::2] = boxes[:, 0::2].clip(0, input_hw[1])
    boxes[:, 1::2] = boxes[:, 1::2].clip(0, input_hw[0])
    keypoints = frame.keypoints_px * scale + offset
    inside = ((keypoints >= 0) & (keypoints < np.array(input_hw[::-1]))).all(axis=2)
    visibility = np.where(inside, frame.visibility, 0).astype(np.int64)
    keep = ((boxes[:, 2:] - boxes[:, :2]) >= _MIN_BOX_SIDE_PX).all(axis=1)
    return image, {
        "boxes": boxes[keep],
        "classes": frame.class_ids[keep],
        "keypoints": keypoints[keep],
        "visibility": visibility[keep],
        "robot_ids": frame.robot_ids[keep],
    }


def build_batch(
    rng: np.random.Generator,
    picked: list[tuple[int, RenderedFrame]],
    input_hw: tuple[int, int],
    augment_strength: float,
    crop_hw: tuple[int, int] | None = None,
) -> Batch:
    """Images of crop_hw (default: the whole input_hw) cut from frames letterboxed to input_hw."""
    crop_hw = crop_hw or input_hw
    if crop_hw[0] > input_hw[0] or crop_hw[1] > input_hw[1]:
        raise ValueError(f"crop {crop_hw} is larger than the input {input_hw}")
    images, targets = [], []
    for slot, frame in picked:
        image, target = _augment_frame(rng, frame, input_hw, augment_strength, crop_hw)
        target["instance"] = slot * 1000 + target["robot_ids"]
        images.append(image)
        targets.append(target)
    most = max(1, max(len(t["classes"]) for t in targets))
    keypoints_count = picked[0][1].keypoints_px.shape[1] if picked[0][1].keypoints_px.size else 22
    size = len(picked)
    boxes = np.zeros((size, most, 4), np.float32)
    classes = np.zeros((size, most), np.int64)
    keypoints = np.zeros((size, most, keypoints_count, 2), np.float32)
    visibility = np.zeros((size, most, keypoints_count), np.int64)
    instance = np.full((size, most), -1, np.int64)
    valid = np.zeros((size, most), bool)
    for i, target in enumerate(targets):
        m = len(target["classes"])
        boxes[i, :m], classes[i, :m], keypoints[i, :m] = (
            target["boxes"],
            target["classes"],
            target["keypoints"],
        )
        visibility[i, :m], instance[i, :m], valid[i, :m] = (
            target["visibility"],
            target["instance"],
            True,
        )
    batch = np.stack(images)[..., ::-1].transpose(0, 3, 1, 2)
    return Batch(
        torch.from_numpy(np.ascontiguousarray(batch)).float().div_(255.0),
        torch.from_numpy(boxes),
        torch.from_numpy(classes),
        torch.from_numpy(keypoints),
        torch.from_numpy(visibility),
        torch.from_numpy(instance),
        torch.from_numpy(valid),
    )
