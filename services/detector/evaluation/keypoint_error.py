"""Mean keypoint pixel error on visible keypoints of detected robots.

Each true robot is matched to at most one detection of its class (best score first, box IoU >=
0.5, greedy); unmatched robots do not count here (missing robots are AP's business). The error
of a matched robot is the pixel distance of each keypoint the truth marks visible (v = 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fleetsight.proto.messages import Detection

from ..softnms import iou_one_to_many
from .sequences import TruthRobot

MATCH_IOU = 0.5


def matched_keypoint_errors(
    robots: tuple[TruthRobot, ...], detections: list[Detection]
) -> np.ndarray:
    """Pixel errors (M,) of the visible keypoints of every matched robot in one frame."""
    if not robots or not detections:
        return np.zeros(0)
    truth_boxes = np.array(
        [[*r.bbox_xywh[:2], *(r.bbox_xywh[:2] + r.bbox_xywh[2:])] for r in robots]
    )
    taken = np.zeros(len(robots), dtype=bool)
    errors: list[np.ndarray] = []
    for detection in sorted(detections, key=lambda d: -d.score):
        overlap = iou_one_to_many(np.asarray(detection.box_xyxy), truth_boxes)
        candidates = [
            k
            for k in range(len(robots))
            if not taken[k] and robots[k].class_id == detection.class_id and overlap[k] >= MATCH_IOU
        ]
        if not candidates:
            continue
        best = max(candidates, key=lambda k: overlap[k])
        taken[best] = True
        visible = robots[best].visibility == 2
        predicted = np.asarray(detection.keypoints)[:, :2]
        errors.append(
            np.linalg.norm(predicted[visible] - robots[best].keypoints_px[visible], axis=1)
        )
    return np.concatenate(errors) if errors else np.zeros(0)


@dataclass
class KeypointErrorAccumulator:
    errors: list[np.ndarray] = field(default_factory=list)

    def add(self, robots: tuple[TruthRobot, ...], detections: list[Detection]) -> None:
        self.errors.append(matched_keypoint_errors(robots, detections))

    def mean_px(self) -> float:
        """Mean over every matched visible keypoint; NaN when nothing was matched."""
        pooled = np.concatenate(self.errors) if self.errors else np.zeros(0)
        return float(pooled.mean()) if len(pooled) else float("nan")
