"""Quick accuracy check of a weights file on freshly rendered evaluation-seed frames (seeds >=
10,000).

Matches detections to the true robots (same class, box IoU >= 0.5, best score first) and reports
recall and the mean pixel error of visible keypoints. This reads the simulator's ground truth, so it
belongs to training/evaluation only, never to the detector's code path. (The full COCO evaluation
is `fleetsight eval detector`, built on top of this package.)

    python -m fleetsight.detector.train.validation --seeds 10001,10002,10003 --heights 1.0,1.5,2.0
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_evaluation_seed
from fleetsight.arena.truth import VISIBLE, FrameTruth
from fleetsight.proto.messages import Detection

from ..backends.detector import Detector
from ..evaluation.coco_metrics import MIN_SCORED_KEYPOINTS
from ..softnms import iou_one_to_many
from .scenes import boxes_xyxy

MATCH_IOU = 0.5


@dataclass
class FrameScore:
    robots: int
    matched: int
    false_positives: int
    keypoint_errors_px: list[float]


def score_frame(detections: list[Detection], truth: FrameTruth) -> FrameScore:
    """Greedy matching by score; keypoint errors (px) of matched robots' visible keypoints. Robots
    with fewer than MIN_SCORED_KEYPOINTS keypoints in the image (slivers at the border) are ignore
    regions, as in `eval detector`: not required, and a detection on one is no false positive."""
    robots = list(truth.in_view())
    required = np.array(
        [(np.asarray(r.visibility) > 0).sum() >= MIN_SCORED_KEYPOINTS for r in robots], bool
    )
    true_boxes = boxes_xyxy(robots, np.float64)
    taken = np.zeros(len(robots), bool)
    errors: list[float] = []
    false_positives = 0
    for detection in sorted(detections, key=lambda d: -d.score):
        overlaps = (
            iou_one_to_many(np.array(detection.box_xyxy), true_boxes)
            if len(robots)
            else np.zeros(0)
        )
        same_class = np.array([r.class_id == detection.class_id for r in robots], bool)
        overlaps = np.where(same_class & ~taken, overlaps, 0.0)
        if len(overlaps) == 0 or overlaps.max() < MATCH_IOU:
            false_positives += 1
            continue
        best = int(overlaps.argmax())
        taken[best] = True
        visible = robots[best].visibility == VISIBLE
        predicted = np.array(detection.keypoints)[:, :2]
        errors += np.linalg.norm(
            predicted[visible] - robots[best].keypoints_px[visible], axis=1
        ).tolist()
    return FrameScore(int(required.sum()), int((taken & required).sum()), false_positives, errors)


def evaluate(
    detector: Detector,
    seeds: list[int],
    heights: list[float],
    robots: int = 5,
    frames: tuple[int, ...] = (0, 45, 90),
) -> dict[str, object]:
    """Recall, false positives, mean visible-keypoint error (px) per camera height, all seeds."""
    by_height: dict[str, dict[str, float | None]] = {}
    for height in heights:
        scores = []
        for seed in seeds:
            arena = Arena.from_config(
                {
                    "seed": require_evaluation_seed(seed),
                    "motion": {"robots": robots},
                    "camera": {"height_m": height},
                }
            )
            for index in frames:
                image, _, truth = arena.render(index)
                scores.append(score_frame(detector.detect([image])[0], truth))
        errors = [e for s in scores for e in s.keypoint_errors_px]
        by_height[f"{height:g}"] = {
            "recall": sum(s.matched for s in scores) / max(1, sum(s.robots for s in scores)),
            "false_positives_per_frame": sum(s.false_positives for s in scores) / len(scores),
            "keypoint_error_px": float(np.mean(errors)) if errors else None,
            "keypoint_error_median_px": float(np.median(errors)) if errors else None,
            "frames": len(scores),
        }
    return {"seeds": seeds, "robots": robots, "by_height": by_height}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--weights", type=Path, help="default: the shipped weights")
    parser.add_argument("--seeds", default="10001,10002,10003")
    parser.add_argument("--heights", default="1.0,1.5,2.0")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--refiner", type=Path, help="refiner weights (default: the shipped file)")
    parser.add_argument("--no-refiner", action="store_true")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (1 is fastest on a busy 2-core host)"
    )
    arguments = parser.parse_args(argv)
    from ..backends.loading import RefinerOption, detector_for
    from ..backends.torch_backend import TorchBackend

    refiner = RefinerOption(False if arguments.no_refiner else None, arguments.refiner)
    detector = detector_for(
        TorchBackend(arguments.weights, threads=arguments.threads), None, refiner
    )
    report = evaluate(
        detector,
        [int(s) for s in arguments.seeds.split(",")],
        [float(h) for h in arguments.heights.split(",")],
    )
    report["weights"] = str(detector.backend.weights_path)
    text = json.dumps(report, indent=2)
    print(text)
    if arguments.json:
        arguments.json.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
