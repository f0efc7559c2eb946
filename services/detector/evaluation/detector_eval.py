"""`fleetsight eval detector`: COCO keypoint and box AP, and keypoint pixel error, per camera
height.

For each camera height (0.5, 1.5, 2.5 m) and each evaluation seed: render one arena sequence of
5 robots, run the detector on every evaluation frame, and score all frames of that height
together ("by_height", pooled) and each seed on its own ("by_seed": {"10000": {"1.5": {...}}}).
Results are JSON-ready: {"model", "seeds", "by_height": {"1.5": {...}, ...}, "by_seed": {...}}.
A lab's own labelled set (COCO keypoints) is scored the same way by `score_frames`, under the key
"all".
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

DEFAULT_SEEDS: tuple[int, ...] = (10000, 10001, 10002, 10003, 10004)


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
        by_height: dict[str, dict[str, float | None]] = {}
        by_seed: dict[str, dict[str, dict[str, float | None]]] = {
            str(seed): {} for seed in self.plan.seeds
        }
        for height_m in self.plan.heights_m:
            pooled, seeds = self._score_height(height_m, progress)
            by_height[self._key(height_m)] = pooled
            for seed, row in seeds.items():
                by_seed[str(seed)][self._key(height_m)] = row
        return {
            "model": model_name,
            "seeds": list(self.plan.seeds),
            "frames_per_sequence": self.plan.frames_per_sequence,
            "robots": ROBOTS,
            "by_height": by_height,
            "by_seed": by_seed,
        }

    @staticmethod
    def _key(height_m: float) -> str:
        return f"{height_m:.1f}"

    def _score_height(
        self, height_m: float, progress: Any
    ) -> tuple[dict[str, float | None], dict[int, dict[str, float | None]]]:
        """(all seeds' frames scored together, each seed's frames on their own): one detection
        per frame feeds both."""
        pooled = _Scores(self.registry)
        per_seed = {seed: _Scores(self.registry) for seed in self.plan.seeds}
        for seed in self.plan.seeds:
            for frame in evaluation_frames(seed, height_m, self.plan.frames_per_sequence):
                detections = self.detector.detect([frame.image_bgr])[0]
                for scores in (pooled, per_seed[seed]):
                    scores.add(frame.image_bgr, frame.robots, detections)
                if progress is not None:
                    progress.update(1)
        return pooled.row(), {seed: scores.row() for seed, scores in per_seed.items()}


class _Scores:
    """COCO AP and keypoint pixel error over the frames added."""

    def __init__(self, registry: RobotRegistry) -> None:
        self.coco = CocoAccumulator(registry)
        self.keypoint_errors = KeypointErrorAccumulator()

    def add(self, image_bgr: np.ndarray, robots: tuple[TruthRobot, ...], detections: Any) -> None:
        height, width = image_bgr.shape[:2]
        self.coco.add(robots, detections, width, height)
        self.keypoint_errors.add(robots, detections)

    def row(self) -> dict[str, float | None]:
        figures = self.coco.figures()
        error = self.keypoint_errors.mean_px()
        return {
            "keypoint_ap": figures.keypoint_ap,
            "keypoint_ap50": figures.keypoint_ap50,
            "box_ap": figures.box_ap,
            "box_ap50": figures.box_ap50,
            "keypoint_error_px": None if math.isnan(error) else error,
            "robots_in_view": len(self.coco.truths),
            "robots_ignored": self.coco.ignored,
            "detections": len(self.coco.results),
        }


def score_frames(
    detector: Detector,
    frames: Iterable[tuple[np.ndarray, tuple[TruthRobot, ...]]],
    registry: RobotRegistry,
    progress: Any = None,
) -> dict[str, float | None]:
    """Detect on every (BGR image, true robots) pair and score them all together."""
    scores = _Scores(registry)
    for image_bgr, robots in frames:
        scores.add(image_bgr, robots, detector.detect([image_bgr])[0])
        if progress is not None:
            progress.update(1)
    return scores.row()


def markdown_table(report: dict[str, Any]) -> str:
    """The report's figures as a Markdown table, one row per camera height."""
    lines = [
        "| camera height (m) | keypoint AP | keypoint AP50 | box AP | box AP50 "
        "| keypoint error (px) | robots in view (ignored) |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [_table_row(height, row) for height, row in report["by_height"].items()]
    by_seed = report.get("by_seed") or {}
    if by_seed:
        lines += [
            "",
            "Per seed:",
            "",
            "| seed | camera height (m) | keypoint AP | keypoint AP50 | box AP | box AP50 "
            "| keypoint error (px) | robots in view (ignored) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        lines += [
            _table_row(f"{seed} | {height}", row)
            for seed, heights in by_seed.items()
            for height, row in heights.items()
        ]
    return "\n".join(lines)


def _table_row(label: str, row: dict[str, Any]) -> str:
    error = "–" if row["keypoint_error_px"] is None else f"{row['keypoint_error_px']:.2f}"
    return (
        f"| {label} | {row['keypoint_ap']:.3f} | {row['keypoint_ap50']:.3f} "
        f"| {row['box_ap']:.3f} | {row['box_ap50']:.3f} | {error} "
        f"| {row['robots_in_view']} ({row.get('robots_ignored', 0)}) |"
    )
