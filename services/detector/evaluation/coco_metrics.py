"""COCO keypoint AP (OKS) and box AP with pycocotools, plus the OKS sigmas of our robots.

OKS per keypoint is exp(-d² / (2 s² (2σ)²)), s² the object's box area. COCO's sigmas come from
how much human labellers disagree; our labels are exact, so instead σ says how far a prediction
may stray before it is nearer a neighbouring keypoint than its own: OKS = 0.5 when the error is
half the distance (3D, metres) to the nearest other keypoint of the same robot, taken relative to
the robot's size (√(length · width) of its keypoints' footprint, which stands in for s):

    σ_i = (nearest_i / 2) / size / √(8 ln 2)

Robots with fewer than MIN_SCORED_KEYPOINTS of their keypoints inside the image (slivers at the
border while entering or leaving the view) are COCO "iscrowd" ignore regions, as KITTI ignores
heavily truncated objects: a detection there is neither a hit nor a false positive, and missing
one costs nothing. Such a robot cannot be posed anyway (PnP needs 4 points).

Each class is scored with its own sigmas (pycocotools takes one sigma vector per run, so one
COCOeval per class) and keypoint AP is the mean over the classes present, as COCOeval itself
averages over categories. Box AP is one ordinary COCOeval over all classes.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field

import numpy as np

from fleetsight.proto.messages import Detection
from fleetsight.robots.registry import RobotRegistry, RobotType

from .sequences import TruthRobot

MIN_SCORED_KEYPOINTS = 4


def keypoint_sigmas(robot: RobotType) -> np.ndarray:
    """Per-keypoint OKS sigmas (22,) of one robot type, from its keypoint geometry (module doc)."""
    points = robot.keypoints_xyz()
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    np.fill_diagonal(distances, np.inf)
    extent = points[:, :2].max(axis=0) - points[:, :2].min(axis=0)
    size = float(np.sqrt(extent[0] * extent[1]))
    sigmas: np.ndarray = distances.min(axis=1) / 2.0 / size / np.sqrt(8.0 * np.log(2.0))
    return sigmas


@dataclass(frozen=True)
class ApFigures:
    """AP averaged over OKS / IoU 0.50:0.95 and at 0.50, fractions 0..1 (-1: nothing to score)."""

    keypoint_ap: float
    keypoint_ap50: float
    box_ap: float
    box_ap50: float


@dataclass
class CocoAccumulator:
    """Collects ground truth and detections frame by frame in COCO's JSON form."""

    registry: RobotRegistry
    images: list[dict[str, object]] = field(default_factory=list)
    truths: list[dict[str, object]] = field(default_factory=list)
    results: list[dict[str, object]] = field(default_factory=list)

    def add(
        self, robots: tuple[TruthRobot, ...], detections: list[Detection], width: int, height: int
    ) -> None:
        image_id = len(self.images) + 1
        self.images.append({"id": image_id, "width": width, "height": height})
        for robot in robots:
            keypoints = np.concatenate([robot.keypoints_px, robot.visibility[:, None]], axis=1)
            keypoints[robot.visibility == 0] = (
                0.0  # COCO: v = 0 means "not labelled", position unused
            )
            x, y, w, h = (float(v) for v in robot.bbox_xywh)
            labelled = int((robot.visibility > 0).sum())
            self.truths.append(
                {
                    "id": len(self.truths) + 1,
                    "image_id": image_id,
                    "category_id": robot.class_id + 1,
                    "bbox": [x, y, w, h],
                    "area": w * h,
                    "iscrowd": int(labelled < MIN_SCORED_KEYPOINTS),
                    "keypoints": keypoints.ravel().tolist(),
                    "num_keypoints": labelled,
                }
            )
        for detection in detections:
            x1, y1, x2, y2 = detection.box_xyxy
            self.results.append(
                {
                    "image_id": image_id,
                    "category_id": detection.class_id + 1,
                    "bbox": [x1, y1, x2 - x1, y2 - y1],
                    "score": detection.score,
                    "keypoints": np.asarray(detection.keypoints).ravel().tolist(),
                }
            )

    @property
    def ignored(self) -> int:
        """Truth robots scored as ignore regions (too few keypoints in the image)."""
        return sum(t["iscrowd"] == 1 for t in self.truths)

    def figures(self) -> ApFigures:
        box = self._evaluate("bbox", None, None)
        per_class = [
            self._evaluate("keypoints", robot.class_id + 1, keypoint_sigmas(robot))
            for robot in self.registry.robot_types
        ]
        scored = [s for s in per_class if s[0] >= 0]
        keypoint_ap = float(np.mean([s[0] for s in scored])) if scored else -1.0
        keypoint_ap50 = float(np.mean([s[1] for s in scored])) if scored else -1.0
        return ApFigures(keypoint_ap, keypoint_ap50, float(box[0]), float(box[1]))

    def _evaluate(
        self, kind: str, category_id: int | None, sigmas: np.ndarray | None
    ) -> tuple[float, float]:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

        if category_id is not None and not any(
            t["category_id"] == category_id and not t["iscrowd"] for t in self.truths
        ):
            return -1.0, -1.0
        categories = [{"id": r.class_id + 1, "name": r.name} for r in self.registry.robot_types]
        with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress chatter
            truth = COCO()
            truth.dataset = {
                "images": self.images,
                "annotations": self.truths,
                "categories": categories,
            }
            truth.createIndex()
            results = [
                r for r in self.results if category_id is None or r["category_id"] == category_id
            ]
            if not results:
                return 0.0, 0.0
            evaluation = COCOeval(truth, truth.loadRes(results), kind)
            if category_id is not None:
                evaluation.params.catIds = [category_id]
            if sigmas is not None:
                evaluation.params.kpt_oks_sigmas = sigmas
            evaluation.evaluate()
            evaluation.accumulate()
            evaluation.summarize()
        return float(evaluation.stats[0]), float(evaluation.stats[1])
