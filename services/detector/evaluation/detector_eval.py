"""`fleetsight eval detector`: COCO keypoint and box AP, and keypoint pixel error, per camera
height.

For each camera height (0.5, 1.5, 2.5 m) and each evaluation seed: render one arena sequence of
5 robots, run the detector on every evaluation frame, and score all frames of that height
together. Results are JSON-ready: {"model", "seeds", "by_height": {"1.5": {...}, ...}}. A lab's
own labelled set (COCO keypoints) is scored the same way by `score_frames`, under the key "all".
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleetsight.arena.seeds import require_evaluation_seed, require_training_seed
from fleetsight.robots.registry import RobotRegistry, load_registry

from ..backends.detector import Detector
from .coco_metrics import CocoAccumulator
from .keypoint_error import KeypointErrorAccumulator
from .sequences import CAMERA_HEIGHTS_M, FRAMES_PER_SEQUENCE, ROBOTS, TruthRobot, evaluation_frames

DEFAULT_SEEDS: tuple[int, ...] = (10000, 10001, 10002)


@dataclass(frozen=True)
class EvaluationPlan:
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    heights_m: tuple[float, ...] = CAMERA_HEIGHTS_M
    frames_per_sequence: int = FRAMES_PER_SEQUENCE
    tuning: bool = False  # training-range seeds, for choosing settings without the evaluation seeds

    def __post_init__(self) -> None:
        if not self.seeds:
            raise ValueError("at least one evaluation seed is needed")
        for seed in self.seeds:
            (require_training_seed if self.tuning else require_evaluation_seed)(seed)
        if self.frames_per_sequence < 1:
            raise ValueError(f"frames per sequence must be >= 1, got {self.frames_per_sequence}")

    @property
    def total_frames(self) -> int:
        return len(self.seeds) * len(self.heights_m) * self.frames_per_sequence


class DetectorEvaluation:
    """Runs one detector over an EvaluationPlan; `progress` is called once per frame."""

    def __init__(
        self, detector: Detector, plan: EvaluationPlan, registry: RobotRegistry | None = None
    ) -> None:
        self.detector = detector
        self.plan = plan
        self.registry = registry or load_registry()

    def run(self, model_name: str, progress: Any = None) -> dict[str, Any]:
        by_height = {self._key(h): self._score_height(h, progress) for h in self.plan.heights_m}
        return {
            "model": model_name,
            "seeds": list(self.plan.seeds),
            "frames_per_sequence": self.plan.frames_per_sequence,
            "robots": ROBOTS,
            "by_height": by_height,
        }

    @staticmethod
    def _key(height_m: float) -> str:
        return f"{height_m:.1f}"

    def _score_height(self, height_m: float, progress: Any) -> dict[str, float | None]:
        frames = (
            (frame.image_bgr, frame.robots)
            for seed in self.plan.seeds
            for frame in evaluation_frames(seed, height_m, self.plan.frames_per_sequence)
        )
        return score_frames(self.detector, frames, self.registry, progress)


def score_frames(
    detector: Detector,
    frames: Iterable[tuple[np.ndarray, tuple[TruthRobot, ...]]],
    registry: RobotRegistry,
    progress: Any = None,
) -> dict[str, float | None]:
    """Detect on every (BGR image, true robots) pair and score them all together."""
    coco = CocoAccumulator(registry)
    keypoint_errors = KeypointErrorAccumulator()
    for image_bgr, robots in frames:
        detections = detector.detect([image_bgr])[0]
        height, width = image_bgr.shape[:2]
        coco.add(robots, detections, width, height)
        keypoint_errors.add(robots, detections)
        if progress is not None:
            progress.update(1)
    figures = coco.figures()
    error = keypoint_errors.mean_px()
    return {
        "keypoint_ap": figures.keypoint_ap,
        "keypoint_ap50": figures.keypoint_ap50,
        "box_ap": figures.box_ap,
        "box_ap50": figures.box_ap50,
        "keypoint_error_px": None if math.isnan(error) else error,
        "robots_in_view": len(coco.truths),
        "robots_ignored": coco.ignored,
        "detections": len(coco.results),
    }


def markdown_table(report: dict[str, Any]) -> str:
    """The report's figures as a Markdown table, one row per camera height."""
    lines = [
        "| camera height (m) | keypoint AP | keypoint AP50 | box AP | box AP50 "
        "| keypoint error (px) | robots in view (ignored) |",
        "|---|---|---|---|---|---|---|",
    ]
    for height, row in report["by_height"].items():
        error = "–" if row["keypoint_error_px"] is None else f"{row['keypoint_error_px']:.2f}"
        lines.append(
            f"| {height} | {row['keypoint_ap']:.3f} | {row['keypoint_ap50']:.3f} "
            f"| {row['box_ap']:.3f} | {row['box_ap50']:.3f} | {error} "
            f"| {row['robots_in_view']} ({row.get('robots_ignored', 0)}) |"
        )
    return "\n".join(lines)
