"""Head decoding in numpy: raw head output (N, D) of one image -> candidate detections in input
pixels.

The same formulas exist in torch for training (train/losses.py: `decode_torch`); a unit test
keeps the two equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layout import HeadLayout


@dataclass(frozen=True)
class Candidates:
    """M candidate detections of one image, input-pixel coordinates.

    boxes_xyxy (M, 4) px; scores (M,) in [0, 1]; class_ids (M,) int; keypoints (M, K, 3) x px, y px,
    confidence in [0, 1]; embeddings (M, E) unit length.
    """

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    class_ids: np.ndarray
    keypoints: np.ndarray
    embeddings: np.ndarray

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    def take(self, index: np.ndarray) -> Candidates:
        return Candidates(
            self.boxes_xyxy[index],
            self.scores[index],
            self.class_ids[index],
            self.keypoints[index],
            self.embeddings[index],
        )


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # tanh form: no overflow warning for large |x|


def _softplus(x: np.ndarray) -> np.ndarray:
    softplus: np.ndarray = np.logaddexp(0.0, x)
    return softplus


def decode(
    raw: np.ndarray,
    layout: HeadLayout,
    anchors_xy: np.ndarray,
    strides: np.ndarray,
    score_threshold: float,
) -> Candidates:
    """raw (N, D) float, anchors_xy (N, 2) px, strides (N,) px -> candidates scoring >=
    score_threshold.

    Each anchor gives one candidate of its best class; its score is that class's sigmoid.
    """
    if raw.ndim != 2 or raw.shape[1] != layout.channels or raw.shape[0] != anchors_xy.shape[0]:
        raise ValueError(
            f"head output shape {raw.shape} does not match {anchors_xy.shape[0]} anchors × "
            f"{layout.channels} channels"
        )
    class_logits = raw[:, layout.classes]
    class_ids = class_logits.argmax(axis=1)
    scores = _sigmoid(class_logits[np.arange(len(raw)), class_ids])
    keep = np.flatnonzero(scores >= score_threshold)
    rows, centres, steps = raw[keep].astype(np.float32), anchors_xy[keep], strides[keep, None]
    distances = _softplus(rows[:, layout.box]) * steps
    boxes = np.concatenate([centres - distances[:, :2], centres + distances[:, 2:]], axis=1)
    keypoint_raw = rows[:, layout.keypoints].reshape(len(keep), layout.num_keypoints, 3)
    keypoint_xy = centres[:, None, :] + keypoint_raw[..., :2] * steps[:, :, None]
    keypoints = np.concatenate([keypoint_xy, _sigmoid(keypoint_raw[..., 2:])], axis=2)
    embeddings = rows[:, layout.embedding]
    embeddings = embeddings / np.maximum(np.linalg.norm(embeddings, axis=1, keepdims=True), 1e-12)
    return Candidates(
        boxes.astype(np.float32),
        scores[keep].astype(np.float32),
        class_ids[keep].astype(np.int64),
        keypoints.astype(np.float32),
        embeddings.astype(np.float32),
    )
