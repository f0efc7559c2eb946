"""Where DeepSORT's association fails: the true pairs of every frame, followed through the stages.

Run over MOT sequences whose detections are derived from the ground truth (det_noise): every
detection is given the gt identity it overlaps best (IoU >= 0.5), every track the gt identity of
the detection it took last. A *true pair* of a frame is a track whose identity has a detection in
that frame. For each true pair we record its squared Mahalanobis distance d1 (the normalised
innovation squared, NIS; chi-square with 4 degrees of freedom if the filter's noise is right),
whether the gate t1 passes it, whether the cascade admits it, whether the stage-2 IoU test would,
and what the tracker did: took the true detection, took another one (a switch in the making), or
took nothing. The reported box's lag is the IoU with the gt box of the filtered box against the
IoU of the detection it was corrected by.

This is the measuring stick of issue 13 (docs/tracker.md, "Pace"); it reads the ground truth, so
it lives with the benchmark, never in the tracker. Run it as
``python -m fleetsight.tracker.evaluation.diagnostics --data DIR [--split train-half]
[--speedup K] [--gap N] [--config FILE] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from fleetsight.common.settings import read_config_file

from ..deepsort.frame_costs import FrameCostModel, FrameCosts
from ..deepsort.observation import Observation, observations_from_boxes
from ..deepsort.spaces import box_iou, boxes_xyxy
from ..deepsort.track import TrackRecord
from ..deepsort.tracker import DeepSortTracker
from ..kalman import MEASUREMENT_DIM
from .mot import MotSequence, apply_protocol, read_sequences
from .settings import DeepSortBenchmarkSettings

_GT_IOU = 0.5
_NIS_QUANTILES = (0.5, 0.9, 0.99)


@dataclass
class PairLog:
    """Per true pair: NIS, gate, cascade, IoU test, and the outcome."""

    nis: list[float] = field(default_factory=list)
    gated_out: int = 0
    cascade_blocked: int = 0
    iou_admits_gated: int = 0
    outcome: dict[str, int] = field(default_factory=lambda: {"true": 0, "wrong": 0, "none": 0})
    gated_outcome: dict[str, int] = field(
        default_factory=lambda: {"true": 0, "wrong": 0, "none": 0}
    )
    stale_pairs: int = 0
    stale_true: int = 0
    filtered_iou: list[float] = field(default_factory=list)
    detection_iou: list[float] = field(default_factory=list)

    def summary(self, gate: float) -> dict[str, Any]:
        pairs = len(self.nis)
        nis = np.array(self.nis) if pairs else np.zeros(1)
        return {
            "true_pairs": pairs,
            "gated_out_share": self.gated_out / max(pairs, 1),
            "cascade_blocked_share": self.cascade_blocked / max(pairs, 1),
            "gated_out_iou_admits_share": self.iou_admits_gated / max(self.gated_out, 1),
            "nis_mean": float(nis.mean()),
            "nis_quantiles": {str(q): float(np.quantile(nis, q)) for q in _NIS_QUANTILES},
            "nis_over_gate_share": float(np.mean(nis > gate)),
            "outcome": dict(self.outcome),
            "gated_out_outcome": dict(self.gated_outcome),
            "stale_pairs": self.stale_pairs,
            "stale_true_share": self.stale_true / max(self.stale_pairs, 1),
            "reported_iou_filtered": float(np.mean(self.filtered_iou or [0.0])),
            "reported_iou_detection": float(np.mean(self.detection_iou or [0.0])),
        }


class _RecordingCosts:
    """Wraps the tracker's FrameCostModel: keeps each frame's d1 and stage matrices."""

    def __init__(self, inner: FrameCostModel) -> None:
        self.inner = inner
        self.d1 = np.zeros((0, 0))
        self.costs = FrameCosts.empty(0, 0)
        self.predicted = np.zeros((0, MEASUREMENT_DIM))

    def measure(
        self,
        tracks: list[TrackRecord],
        means: np.ndarray,
        covariances: np.ndarray,
        observations: list[Observation],
        measurements: np.ndarray,
    ) -> FrameCosts:
        self.costs = self.inner.measure(tracks, means, covariances, observations, measurements)
        self.predicted = means[:, :MEASUREMENT_DIM].copy()
        space = self.inner.space
        if len(tracks) and len(observations):
            projected, innovation = space.kalman.project_many(
                means, covariances, space.measurement_std(means[:, :MEASUREMENT_DIM])
            )
            self.d1 = space.kalman.gating_distances(projected, innovation, measurements)
        else:
            self.d1 = np.zeros((len(tracks), len(observations)))
        return self.costs


def gt_identities(boxes_xyxy_: np.ndarray, gt_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gt id (D,) of each detection box (D, 4) (-1: none overlaps >= 0.5) and the gt boxes
    (D, 4) they were given (NaN where none), by Hungarian matching on IoU."""
    ids = np.full(len(boxes_xyxy_), -1, dtype=int)
    matched = np.full((len(boxes_xyxy_), 4), np.nan)
    if not len(boxes_xyxy_) or not len(gt_rows):
        return ids, matched
    gt_boxes = np.hstack([gt_rows[:, 2:4], gt_rows[:, 2:4] + gt_rows[:, 4:6]])
    iou = box_iou(boxes_xyxy_, gt_boxes)
    rows, cols = linear_sum_assignment(-iou)
    good = iou[rows, cols] >= _GT_IOU
    ids[rows[good]] = gt_rows[cols[good], 1].astype(int)
    matched[rows[good]] = gt_boxes[cols[good]]
    return ids, matched


def diagnose_sequence(
    sequence: MotSequence, settings: DeepSortBenchmarkSettings, log: PairLog
) -> None:
    """Track one (protocol-applied) sequence, adding its true pairs to ``log``."""
    tracker = DeepSortTracker(settings.tracker)
    recorder = _RecordingCosts(tracker._costs)
    tracker._costs = recorder  # type: ignore[assignment]
    identity: dict[int, int] = {}  # track_id -> gt id of its last detection
    gate = recorder.inner.mahalanobis_gate
    counted = (
        (sequence.gt[:, 6] == 1) & (sequence.gt[:, 7] == 1)
        if sequence.has_class_labels
        else np.ones(len(sequence.gt), dtype=bool)
    )
    gt = sequence.gt[counted]
    for frame in range(1, sequence.length + 1):
        rows = sequence.detections_in(frame)
        rows = rows[rows[:, 6] >= settings.min_score]
        boxes = np.hstack([rows[:, 2:4], rows[:, 2:4] + rows[:, 4:6]])
        det_ids, det_gt_boxes = gt_identities(boxes, gt[gt[:, 0] == frame])
        observations, _ = observations_from_boxes(boxes, np.clip(rows[:, 6], 0.0, 1.0))
        before = list(tracker.tracks)
        confirmed = {t.track_id for t in before if t.is_confirmed}
        missed_before = {t.track_id: t.time_since_update for t in before}
        tracker.step(frame, (frame - 1) / sequence.frame_rate, observations, messages=False)
        taken = _taken_detections(before, boxes)
        for row, track in enumerate(before):
            true_id = identity.get(track.track_id)
            if true_id is None or track.track_id not in confirmed:
                continue
            hits = np.flatnonzero(det_ids == true_id)
            if not len(hits):
                continue
            j = int(hits[0])
            stale = missed_before[track.track_id] > 0
            _log_pair(log, recorder, row, j, gate, stale, taken.get(track.track_id))
            if taken.get(track.track_id) == j:
                filtered = boxes_xyxy(track.mean[None, :4])
                truth = det_gt_boxes[j][None]
                log.filtered_iou.append(float(box_iou(filtered, truth)[0, 0]))
                log.detection_iou.append(float(box_iou(boxes[j][None], truth)[0, 0]))
        for track in tracker.tracks:
            took = taken_index(track, boxes) if track.time_since_update == 0 else None
            if took is not None and det_ids[took] >= 0:
                identity[track.track_id] = int(det_ids[took])


def _log_pair(
    log: PairLog,
    recorder: _RecordingCosts,
    row: int,
    j: int,
    gate: float,
    stale: bool,
    taken: int | None,
) -> None:
    d1 = float(recorder.d1[row, j])
    log.nis.append(d1)
    outcome = "none" if taken is None else ("true" if taken == j else "wrong")
    log.outcome[outcome] += 1
    if stale:  # missed last frame: a later cascade level, and no stage-2 IoU rescue
        log.stale_pairs += 1
        log.stale_true += outcome == "true"
    if d1 > gate:
        log.gated_out += 1
        log.gated_outcome[outcome] += 1
        if np.isfinite(recorder.costs.proximity[row, j]):
            log.iou_admits_gated += 1
    elif not np.isfinite(recorder.costs.cascade[row, j]):
        log.cascade_blocked += 1


def _taken_detections(before: list[TrackRecord], boxes: np.ndarray) -> dict[int, int]:
    """track_id -> index of the detection it took this frame (tracks updated this frame)."""
    taken = {}
    for track in before:
        if track.time_since_update == 0:
            j = taken_index(track, boxes)
            if j is not None:
                taken[track.track_id] = j
    return taken


def taken_index(track: TrackRecord, boxes: np.ndarray) -> int | None:
    """The detection (index into boxes (D, 4)) whose box the track kept as its last one."""
    if track.last_box_xyxy is None or not len(boxes):
        return None
    same = np.flatnonzero(np.all(boxes == np.asarray(track.last_box_xyxy)[None], axis=1))
    return int(same[0]) if len(same) else None


def diagnose(
    data: Path, det: str, split: str, speedup: int, gap: int, settings: DeepSortBenchmarkSettings
) -> dict[str, Any]:
    log = PairLog()
    for sequence in read_sequences(data, det):
        diagnose_sequence(apply_protocol(sequence, split, gap, speedup), settings, log)
    gate = float(chi2.ppf(settings.tracker.mahalanobis_gate_probability, MEASUREMENT_DIM))
    return {
        "data": str(data),
        "det": det,
        "split": split,
        "speedup": speedup,
        "gap": gap,
        "gate": gate,
        **log.summary(gate),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--det", default="det_noise")
    parser.add_argument("--split", default="train-half")
    parser.add_argument("--speedup", type=int, default=1)
    parser.add_argument("--gap", type=int, default=1)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--json", type=Path)
    arguments = parser.parse_args(argv)
    settings = DeepSortBenchmarkSettings()
    if arguments.config is not None:  # the --config file of `eval tracking` (YAML or JSON)
        settings = DeepSortBenchmarkSettings(**read_config_file(arguments.config))
    result = diagnose(
        arguments.data, arguments.det, arguments.split, arguments.speedup, arguments.gap, settings
    )
    text = json.dumps(result, indent=1)
    print(text)
    if arguments.json is not None:
        arguments.json.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
