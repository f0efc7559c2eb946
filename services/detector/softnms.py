"""Soft-NMS (Bodla et al. 2017), class-aware: Gaussian (default), linear and hard.

Gaussian: s_j <- s_j · exp(-IoU(b_i, b_j)² / σ); linear: s_j <- s_j · (1 - IoU) when IoU >= the IoU
threshold; hard: s_j <- 0 when IoU >= the threshold (classic NMS). Boxes whose decayed score falls
under `score_threshold` are discarded. Each round picks the best remaining box and decays all others
of its class at once (vectorised over the candidates); boxes of different classes never interact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import get_args

import numpy as np

from .settings import NetworkDetectorSettings, SoftNmsMethod

_DEFAULTS = NetworkDetectorSettings()  # the settings write each default once


@dataclass(frozen=True)
class SoftNmsParams:
    """Defaults: the detector settings' soft_nms_* and score_threshold (settings.py)."""

    method: SoftNmsMethod = _DEFAULTS.soft_nms_method
    sigma: float = _DEFAULTS.soft_nms_sigma
    iou_threshold: float = _DEFAULTS.soft_nms_iou_threshold
    score_threshold: float = _DEFAULTS.score_threshold

    def __post_init__(self) -> None:
        if self.method not in get_args(SoftNmsMethod):
            raise ValueError(
                f"unknown Soft-NMS method {self.method!r}; use gaussian, linear or hard"
            )
        if self.sigma <= 0.0:
            raise ValueError(f"sigma must be > 0, got {self.sigma}")
        if not 0.0 <= self.iou_threshold <= 1.0:
            raise ValueError(f"iou_threshold must lie in [0, 1], got {self.iou_threshold}")

    @classmethod
    def from_settings(cls, settings: NetworkDetectorSettings) -> SoftNmsParams:
        return cls(
            method=settings.soft_nms_method,
            sigma=settings.soft_nms_sigma,
            iou_threshold=settings.soft_nms_iou_threshold,
            score_threshold=settings.score_threshold,
        )


def iou_one_to_many(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) xyxy against boxes (M, 4) xyxy -> (M,)."""
    top_left = np.maximum(box[:2], boxes[:, :2])
    bottom_right = np.minimum(box[2:], boxes[:, 2:])
    intersection = np.prod(np.clip(bottom_right - top_left, 0.0, None), axis=1)
    area = np.prod(box[2:] - box[:2])
    areas = np.prod(boxes[:, 2:] - boxes[:, :2], axis=1)
    iou: np.ndarray = intersection / np.maximum(area + areas - intersection, 1e-12)
    return iou


def _decay(iou: np.ndarray, params: SoftNmsParams) -> np.ndarray:
    if params.method == "gaussian":
        return np.exp(-(iou**2) / params.sigma)
    overlapping = iou >= params.iou_threshold
    if params.method == "linear":
        return np.where(overlapping, 1.0 - iou, 1.0)
    return np.where(overlapping, 0.0, 1.0)


def soft_nms(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    params: SoftNmsParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """boxes (M, 4) px, scores (M,), class ids (M,) -> (kept indices (P,) best first, their
    decayed scores (P,)); params None: the defaults."""
    params = params or SoftNmsParams()
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    current = np.asarray(scores, dtype=np.float64).copy()
    classes = np.asarray(class_ids)
    if not (len(boxes) == len(current) == len(classes)):
        raise ValueError(
            f"boxes ({len(boxes)}), scores ({len(current)}) and class ids ({len(classes)}) "
            "differ in length"
        )
    alive = current >= params.score_threshold
    kept: list[int] = []
    kept_scores: list[float] = []
    while alive.any():
        best = int(np.flatnonzero(alive)[np.argmax(current[alive])])
        kept.append(best)
        kept_scores.append(float(current[best]))
        alive[best] = False
        rivals = np.flatnonzero(alive & (classes == classes[best]))
        if len(rivals):
            current[rivals] *= _decay(iou_one_to_many(boxes[best], boxes[rivals]), params)
            alive[rivals] = current[rivals] >= params.score_threshold
    return np.array(kept, dtype=np.int64), np.array(kept_scores, dtype=np.float64)
