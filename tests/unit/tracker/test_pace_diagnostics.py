"""The pace diagnostics (evaluation/diagnostics.py) on hand-made sequences: true pairs counted,
gate rejections and outcomes told apart."""

import numpy as np

from fleetsight.tracker.evaluation.diagnostics import PairLog, diagnose_sequence, gt_identities
from fleetsight.tracker.evaluation.mot import MotSequence
from fleetsight.tracker.evaluation.settings import DeepSortBenchmarkSettings


def walking(step_px: float, frames: int = 30, reverse_at: int | None = None) -> MotSequence:
    """One 40 x 100 px pedestrian moving step_px per frame (reversing at reverse_at), detected
    exactly in every frame."""
    gt, x = [], 100.0
    for frame in range(1, frames + 1):
        x += step_px if reverse_at is None or frame < reverse_at else -step_px
        gt.append([frame, 7, x, 50, 40, 100, 1, 1, 1.0])
    gt = np.array(gt)
    detections = np.hstack(
        [gt[:, :1], -np.ones((frames, 1)), gt[:, 2:6], np.full((frames, 1), 0.9)]
    )
    return MotSequence("WALK", 30.0, frames, 1920, 1080, gt, detections)


def test_detections_take_the_identity_they_overlap_and_none_elsewhere():
    gt_rows = np.array([[1, 7, 100, 50, 40, 100, 1, 1, 1.0], [1, 8, 400, 50, 40, 100, 1, 1, 1.0]])
    boxes = np.array([[402.0, 50, 442, 150], [100, 50, 140, 150], [900, 900, 940, 1000]])
    ids, matched = gt_identities(boxes, gt_rows)
    assert ids.tolist() == [8, 7, -1]
    assert np.isnan(matched[2]).all()


def test_a_steady_walker_gives_true_pairs_all_taken_inside_the_gate():
    log = PairLog()
    diagnose_sequence(walking(3.0), DeepSortBenchmarkSettings(), log)
    summary = log.summary(9.49)
    # Confirmed from frame 2 on (n_init 2): a true pair in each of frames 3..30.
    assert summary["true_pairs"] == 28
    assert summary["outcome"] == {"true": 28, "wrong": 0, "none": 0}
    assert summary["gated_out_share"] == 0.0


def test_a_reversal_shows_as_gated_out_pairs_left_with_nothing():
    log = PairLog()
    diagnose_sequence(walking(8.0, frames=40, reverse_at=20), DeepSortBenchmarkSettings(), log)
    summary = log.summary(9.49)
    assert summary["gated_out_share"] > 0
    assert summary["gated_out_outcome"]["none"] > 0
    assert summary["nis_quantiles"]["0.99"] > 9.49
