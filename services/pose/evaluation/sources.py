"""Where an evaluation's keypoints come from.

A `KeypointSource` turns one rendered frame into DetectionSet-style detections. Only evaluation
and tuning code uses these (they read the simulator's ground truth, which perception never does):

* `TrueKeypointSource`: the true projections plus Gaussian pixel noise (the solver's own limit),
  optionally corrupted the way a detector fails: occluded keypoints get a low confidence and a
  displaced position, and a few visible keypoints become outliers that keep a high confidence.
* `DetectorKeypointSource`: runs the trained detector (keypoint network + refiner) on the rendered
  pixels; the truth is used only afterwards, to pair each robot with its detection (box IoU >= 0.5,
  best score first). A robot no detection pairs with is reported with detection None (missed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fleetsight.arena.truth import OCCLUDED, OUTSIDE, FrameTruth, RobotTruth
from fleetsight.detector.softnms import iou_one_to_many
from fleetsight.proto.messages import Detection


@dataclass(frozen=True)
class SourcedDetection:
    """A detection and the truth it should be compared with; detection None: the robot was
    missed."""

    detection: Detection | None
    truth: RobotTruth


class KeypointSource(Protocol):
    name: str
    needs_image: bool  # False: detections come from the truth alone, so frames need not be rendered

    def detections(
        self, image_bgr: np.ndarray | None, truth: FrameTruth
    ) -> list[SourcedDetection]: ...


@dataclass(frozen=True)
class Corruption:
    """How detector-like failures are planted (all zero: clean keypoints)."""

    outlier_probability: float = 0.0  # per visible keypoint
    outlier_offset_px: tuple[float, float] = (8.0, 40.0)
    occluded_offset_px: tuple[float, float] = (0.0, 0.0)
    visible_confidence: tuple[float, float] = (0.75, 1.0)
    outlier_confidence: tuple[float, float] = (0.6, 1.0)
    occluded_confidence: tuple[float, float] = (0.15, 0.45)


class TrueKeypointSource:
    """True keypoints + N(0, noise_px^2) per axis; keypoints outside the image get confidence 0."""

    needs_image = False

    def __init__(
        self,
        noise_px: float = 1.0,
        corruption: Corruption | None = None,
        seed: int = 0,
        minimum_in_view: int = 1,
    ) -> None:
        self.noise_px = noise_px
        self.corruption = corruption or Corruption()
        self.minimum_in_view = minimum_in_view
        self.name = f"true_keypoints_{noise_px:g}px"
        self._rng = np.random.default_rng(seed)

    def detections(self, image_bgr: np.ndarray | None, truth: FrameTruth) -> list[SourcedDetection]:
        sourced = []
        for robot in truth.in_view():
            if int(np.sum(robot.visibility != OUTSIDE)) < self.minimum_in_view:
                continue
            sourced.append(SourcedDetection(self._detection(robot, truth), robot))
        return sourced

    def _detection(self, robot: RobotTruth, truth: FrameTruth) -> Detection:
        corruption, rng = self.corruption, self._rng
        count = len(robot.keypoints_px)
        pixels = np.nan_to_num(robot.keypoints_px, nan=-1.0) + rng.normal(
            0.0, self.noise_px, (count, 2)
        )
        confidence = rng.uniform(*corruption.visible_confidence, count)
        occluded = robot.visibility == OCCLUDED
        confidence[occluded] = rng.uniform(*corruption.occluded_confidence, int(occluded.sum()))
        pixels[occluded] += _random_offsets(rng, int(occluded.sum()), corruption.occluded_offset_px)
        outliers = (robot.visibility > OCCLUDED) & (
            rng.uniform(size=count) < corruption.outlier_probability
        )
        pixels[outliers] += _random_offsets(rng, int(outliers.sum()), corruption.outlier_offset_px)
        confidence[outliers] = rng.uniform(*corruption.outlier_confidence, int(outliers.sum()))
        outside = robot.visibility == OUTSIDE
        confidence[outside] = 0.0
        pixels[outside] = np.clip(
            pixels[outside], 0.0, [truth.camera.width - 1, truth.camera.height - 1]
        )
        return Detection(
            class_id=robot.class_id,
            class_name=robot.class_name,
            score=1.0,
            box_xyxy=_box_xyxy(robot),
            keypoints=np.column_stack([pixels, confidence]).tolist(),
        )


def _box_xyxy(robot: RobotTruth) -> list[float]:
    """[x1, y1, x2, y2] pixels of a robot in view (`FrameTruth.in_view` yields only those)."""
    if robot.bbox_xywh is None:
        raise ValueError(f"robot {robot.robot_id} is not in view: it has no box")
    x, y, w, h = robot.bbox_xywh
    return [float(x), float(y), float(x + w), float(y + h)]


def _random_offsets(
    rng: np.random.Generator, count: int, magnitude_px: tuple[float, float]
) -> np.ndarray:
    """(count, 2) offsets in random directions with lengths uniform in magnitude_px."""
    angle = rng.uniform(0, 2 * np.pi, count)
    length = rng.uniform(*magnitude_px, count)
    return np.column_stack([np.cos(angle), np.sin(angle)]) * length[:, None]


class DetectorKeypointSource:
    """The real pipeline's keypoints: `detect` (BGR frame -> detections) on the rendered image."""

    name = "detector"
    needs_image = True

    def __init__(
        self,
        detect: Callable[[np.ndarray], list[Detection]],
        minimum_in_view: int = 4,
        match_iou: float = 0.5,
    ) -> None:
        self._detect = detect
        self.minimum_in_view = minimum_in_view
        self.match_iou = match_iou

    def detections(self, image_bgr: np.ndarray | None, truth: FrameTruth) -> list[SourcedDetection]:
        if image_bgr is None:
            raise ValueError("the detector source needs the rendered image")
        robots = [
            r
            for r in truth.in_view()
            if int(np.sum(r.visibility != OUTSIDE)) >= self.minimum_in_view
        ]
        detections = sorted(self._detect(image_bgr), key=lambda d: -d.score)
        truth_boxes = np.array([_box_xyxy(r) for r in robots], dtype=np.float64).reshape(-1, 4)
        paired: dict[int, Detection] = {}
        for detection in detections:
            overlap = iou_one_to_many(np.asarray(detection.box_xyxy, dtype=float), truth_boxes)
            overlap[list(paired)] = 0.0
            if len(overlap) and overlap.max() >= self.match_iou:
                paired[int(overlap.argmax())] = detection
        return [SourcedDetection(paired.get(i), robot) for i, robot in enumerate(robots)]
