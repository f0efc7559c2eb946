"""Evaluation frames: arena renders with evaluation seeds (>= 10,000) and their ground truth.

Ground truth is read here, by the evaluation only; the detector sees nothing but the pixels.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from fleetsight.arena.scene import Arena

CAMERA_HEIGHTS_M: tuple[float, ...] = (0.5, 1.5, 2.5)
ROBOTS = 5
FRAMES_PER_SEQUENCE = 12
FRAME_STRIDE = 15  # every 0.5 s at 30 fps: consecutive frames are near duplicates


@dataclass(frozen=True)
class TruthRobot:
    """One robot in view: class id, box (4,) x, y, w, h px, keypoints (22, 2) px, visibility (22,)
    COCO v."""

    class_id: int
    bbox_xywh: np.ndarray
    keypoints_px: np.ndarray
    visibility: np.ndarray


@dataclass(frozen=True)
class EvaluationFrame:
    seed: int
    height_m: float
    frame_index: int
    image_bgr: np.ndarray
    robots: tuple[TruthRobot, ...]


def arena_config(seed: int, height_m: float, robots: int = ROBOTS) -> dict[str, object]:
    """The arena of one evaluation sequence: the default camera and scene at the given height. The
    seed comes checked from EvaluationPlan (an evaluation seed, or a training seed for tuning)."""
    return {"seed": int(seed), "camera": {"height_m": height_m}, "motion": {"robots": robots}}


def evaluation_frames(
    seed: int, height_m: float, frames: int = FRAMES_PER_SEQUENCE, stride: int = FRAME_STRIDE
) -> Iterator[EvaluationFrame]:
    """Render `frames` frames, `stride` apart, of the sequence (seed, height_m)."""
    arena = Arena.from_config(arena_config(seed, height_m))
    for frame_index in range(0, frames * stride, stride):
        image, _, truth = arena.render(frame_index)
        robots = tuple(
            TruthRobot(
                r.class_id,
                np.asarray(r.bbox_xywh, dtype=np.float64),
                np.nan_to_num(r.keypoints_px, nan=0.0),
                np.asarray(r.visibility, dtype=np.int64),
            )
            for r in truth.in_view()
        )
        yield EvaluationFrame(seed, height_m, frame_index, image, robots)
