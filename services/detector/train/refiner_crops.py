"""The keypoint refiner's training crops from rendered frames: jittered boxes (as a detector would
give), mirror, colour.

Mirroring is label-preserving because every registry robot is mirror-symmetric about its forward
axis: a mirrored robot looks like the robot itself with its left and right keypoints swapped
(fleetsight.robots.mirror.mirror_index; a unit test checks the symmetry on the registry).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..refiner.crops import crop_window, cut_crop
from .batches import colour_jitter
from .scenes import RenderedFrame

MIN_BOX_SIDE_PX = 6.0
CropSample = tuple[np.ndarray, np.ndarray, np.ndarray, int]
"""crop (S, S, 3) uint8 BGR, keypoints (K, 2) crop px, visibility (K,) COCO v, class id."""
MIN_LABELLED_KEYPOINTS = 4


@dataclass
class CropBatch:
    """crops (B, 3, S, S) float RGB [0, 1]; keypoints (B, K, 2) crop px; labelled (B, K) bool (in
    the image and inside the crop); visible (B, K) bool (COCO v = 2 and inside the crop); classes
    (B,) int."""

    crops: torch.Tensor
    keypoints: torch.Tensor
    labelled: torch.Tensor
    visible: torch.Tensor
    classes: torch.Tensor


def _jittered_box(rng: np.random.Generator, box: np.ndarray, strength: float) -> np.ndarray:
    size = box[2:] - box[:2]
    centre = (box[:2] + box[2:]) / 2.0 + rng.normal(0.0, 0.06 * strength, 2).clip(
        -0.15, 0.15
    ) * size.max()
    size = size * np.exp(rng.normal(0.0, 0.1 * strength, 2).clip(-0.3, 0.3))
    return np.concatenate([centre - size / 2.0, centre + size / 2.0])


def frame_crops(
    rng: np.random.Generator,
    frame: RenderedFrame,
    crop_size: int,
    expand: float,
    flip: np.ndarray,
    strength: float,
    keep_whole: float = 1.0,
) -> list[CropSample]:
    """Per usable robot: (crop (S, S, 3) uint8 BGR, keypoints (K, 2) crop px, visibility (K,) 0/1/2,
    class id). flip (C, K): mirror_index. keep_whole: probability of keeping a robot with every
    keypoint inside the image (below 1: robots cut by the frame border weigh more)."""
    out = []
    for index in range(len(frame.class_ids)):
        box = frame.boxes_xyxy[index].astype(np.float64)
        in_image = int((frame.visibility[index] > 0).sum())
        if (box[2:] - box[:2]).min() < MIN_BOX_SIDE_PX or in_image < MIN_LABELLED_KEYPOINTS:
            continue
        if in_image == frame.visibility.shape[1] and rng.random() >= keep_whole:
            continue
        window = crop_window(_jittered_box(rng, box, strength), crop_size, expand)
        crop = cut_crop(frame.image_bgr, window, crop_size)
        keypoints = window.to_crop(frame.keypoints_px[index])
        visibility = frame.visibility[index].astype(np.int64).copy()
        inside = ((keypoints >= 0) & (keypoints < crop_size)).all(axis=1)
        visibility[~inside] = 0
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
            twin = flip[frame.class_ids[index]]
            keypoints = np.stack([crop_size - 1 - keypoints[:, 0], keypoints[:, 1]], axis=1)[twin]
            visibility = visibility[twin]
        out.append(
            (
                colour_jitter(rng, np.ascontiguousarray(crop), strength),
                keypoints,
                visibility,
                int(frame.class_ids[index]),
            )
        )
    return out


def stack_crops(samples: list[CropSample]) -> CropBatch:
    crops = np.stack([s[0] for s in samples])[..., ::-1].transpose(0, 3, 1, 2)
    keypoints = np.stack([s[1] for s in samples]).astype(np.float32)
    visibility = np.stack([s[2] for s in samples])
    return CropBatch(
        torch.from_numpy(np.ascontiguousarray(crops)).float().div_(255.0),
        torch.from_numpy(keypoints),
        torch.from_numpy(visibility > 0),
        torch.from_numpy(visibility == 2),
        torch.tensor([s[3] for s in samples], dtype=torch.long),
    )
