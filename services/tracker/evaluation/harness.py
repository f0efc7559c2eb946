"""The benchmark: run a tracker over every sequence at every gap and score it with TrackEval."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .box_trackers import BoxTracker
from .mot import MotSequence, apply_protocol
from .scoring import score

TrackerFactory = Callable[[float], BoxTracker]
"""frame rate (Hz) -> a fresh tracker for one sequence."""


@dataclass(frozen=True)
class GapResult:
    gap: int
    metrics: dict[str, float]
    sequences: int
    frames: int


def track_sequence(tracker: BoxTracker, sequence: MotSequence) -> np.ndarray:
    """The tracker's output rows (K, 6): frame, id, left, top, width, height."""
    rows: list[np.ndarray] = []
    for frame in range(1, sequence.length + 1):
        detections = sequence.detections_in(frame)
        boxes = np.hstack([detections[:, 2:4], detections[:, 2:4] + detections[:, 4:6]])
        tracked_boxes, ids = tracker.update(boxes, detections[:, 6])
        if len(ids):
            xywh = np.hstack([tracked_boxes[:, :2], tracked_boxes[:, 2:] - tracked_boxes[:, :2]])
            rows.append(np.hstack([np.full((len(ids), 1), frame), ids[:, None], xywh]))
    return np.vstack(rows) if rows else np.zeros((0, 6))


def evaluate_gap(
    make_tracker: TrackerFactory,
    sequences: list[MotSequence],
    split: str,
    gap: int,
    progress: Callable[[str], None] | None = None,
    speedup: int = 1,
) -> GapResult:
    """One gap: every sequence under the protocol (played ``speedup`` times faster), tracked by a
    fresh tracker, scored together."""
    selected = [apply_protocol(sequence, split, gap, speedup) for sequence in sequences]
    outputs = {}
    for sequence in selected:
        tracker = make_tracker(sequence.frame_rate)
        # Trackers that read the image size (GLoMOT's pseudo-depth) are told it.
        set_image_size = getattr(tracker, "set_image_size", None)
        if set_image_size is not None:
            set_image_size(sequence.width, sequence.height)
        outputs[sequence.name] = track_sequence(tracker, sequence)
        if progress is not None:
            progress(sequence.name)
    return GapResult(gap, score(selected, outputs), len(selected), sum(s.length for s in selected))


def evaluate_gaps(
    make_tracker: TrackerFactory,
    sequences: list[MotSequence],
    split: str,
    gaps: list[int],
    speedup: int = 1,
    on_gap: Callable[[int], None] | None = None,
    on_sequence: Callable[[str], None] | None = None,
) -> list[GapResult]:
    """`evaluate_gap` for each gap in turn; ``on_gap`` hears of each gap before it starts."""
    results = []
    for gap in gaps:
        if on_gap is not None:
            on_gap(gap)
        results.append(evaluate_gap(make_tracker, sequences, split, gap, on_sequence, speedup))
    return results
