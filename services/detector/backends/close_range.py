"""The detector's close-range pass: robots close to the camera fill and overflow the frame, larger
than anything the network reads well (docs/detector.md, "Robots close to the camera"). When a
first-pass candidate spans most of the frame, the network reads the frame again shrunk inside
its input (grey around it), and those candidates join the first pass's before Soft-NMS.

Everything here is in the first pass's input pixels, so Soft-NMS and the inverse letterbox run
as they do for one pass.
"""

from __future__ import annotations

import numpy as np

from ..network.decode import Candidates
from ..network.letterbox import LetterboxTransform


def spans_frame(candidates: Candidates, transform: LetterboxTransform, trigger: float) -> bool:
    """Whether any candidate box (input px) spans more than `trigger` of the frame's width or
    height."""
    if not len(candidates):
        return False
    sizes = candidates.boxes_xyxy[:, 2:] - candidates.boxes_xyxy[:, :2]
    frame = np.array([transform.source_width, transform.source_height]) * transform.scale
    return bool(((sizes / frame) > trigger).any())


def moved_between_inputs(
    candidates: Candidates, source: LetterboxTransform, target: LetterboxTransform
) -> Candidates:
    """Candidates in `source`'s input pixels -> the same frame points in `target`'s input pixels
    (boxes not clipped; keypoint confidences unchanged)."""
    corners = candidates.boxes_xyxy.reshape(-1, 2, 2)
    boxes = target.to_input(source.to_source(corners)).reshape(-1, 4)
    keypoints = candidates.keypoints.copy()
    keypoints[..., :2] = target.to_input(source.to_source(keypoints[..., :2]))
    return Candidates(
        boxes, candidates.scores, candidates.class_ids, keypoints, candidates.embeddings
    )


def concatenated(first: Candidates, second: Candidates) -> Candidates:
    return Candidates(
        np.concatenate([first.boxes_xyxy, second.boxes_xyxy]),
        np.concatenate([first.scores, second.scores]),
        np.concatenate([first.class_ids, second.class_ids]),
        np.concatenate([first.keypoints, second.keypoints]),
        np.concatenate([first.embeddings, second.embeddings]),
    )


def parts_of_close_robots(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    frame_wh: tuple[int, int],
    trigger: float,
    containment: float,
) -> np.ndarray:
    """(M,) bool: detections that are a part of a close robot — their box lies at least
    `containment` (intersection / own area) inside a better-scoring box of the same class that
    spans more than `trigger` of the frame's width or height. A robot filling the frame shows
    wheels, arm and plate that look like small robots of its type; nothing else can hide inside
    such a box without being mostly occluded by it. boxes (M, 4) frame px; scores (M,)."""
    drop = np.zeros(len(scores), bool)
    if len(scores) < 2:
        return drop
    sizes = boxes_xyxy[:, 2:] - boxes_xyxy[:, :2]
    spans = ((sizes / np.asarray(frame_wh, np.float64)) > trigger).any(axis=1)
    own_area = np.maximum(sizes.prod(axis=1), 1e-9)
    for big in np.flatnonzero(spans):
        low = np.maximum(boxes_xyxy[:, :2], boxes_xyxy[big, :2])
        high = np.minimum(boxes_xyxy[:, 2:], boxes_xyxy[big, 2:])
        inside = np.clip(high - low, 0.0, None).prod(axis=1) / own_area
        part = (inside >= containment) & (class_ids == class_ids[big]) & (scores < scores[big])
        part[big] = False
        drop |= part & (own_area < own_area[big])
    return drop
