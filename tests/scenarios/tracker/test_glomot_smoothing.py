"""GLoMOT's reported box (reported_box: smoothed): a jittered walker's box is steadier and nearer
the truth at 30 fps, reported as detected across gaps longer than smoothing_max_gap_s, and the
filter survives save / restore."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fleetsight.tracker.deepsort.observation import Observation
from fleetsight.tracker.glomot.network import load_weights
from fleetsight.tracker.glomot.settings import GlomotSettings
from fleetsight.tracker.glomot.state import state_from_dict, state_to_dict
from fleetsight.tracker.glomot.tracker import GlomotTracker


@pytest.fixture(scope="module")
def shipped():
    return load_weights()


def _truth(t: float, k: int) -> np.ndarray:
    """Walker k's true box [x1, y1, x2, y2] at t seconds: 100 px tall, 60 px/s to the right."""
    cx, cy = 150 + 300 * k + 60 * t, 300 + 20 * k
    return np.array([cx - 20, cy - 50, cx + 20, cy + 50])


def _run(tracker: GlomotTracker, fps: float, frames: int, start: int = 0, seed: int = 0):
    """Three walkers with 3 px box jitter; per frame the (reported, detected, true) boxes of
    walker 0's confirmed, matched track."""
    rng = np.random.default_rng(seed + start)
    out = []
    for frame in range(start, start + frames):
        t = frame / fps
        truth = [_truth(t, k) for k in range(3)]
        detected = [b + rng.normal(0, 3, 4) for b in truth]
        observations = [Observation.from_box_xyxy(b, score=0.9) for b in detected]
        step = tracker.step(frame, t, observations, image_height=720.0)
        for track in step.tracks:
            if track.state == "confirmed" and track.time_since_update == 0:
                reported = np.array(track.box_xyxy)
                if np.abs(reported - truth[0]).max() < 20:
                    out.append((reported, detected[0], truth[0]))
    return out


def test_at_30_fps_the_smoothed_box_is_nearer_the_truth_than_the_detection(shipped):
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    rows = _run(tracker, 30.0, 60)[10:]  # after the filter settled
    assert len(rows) >= 45
    reported = np.mean([np.abs(r - t).mean() for r, _, t in rows])
    detected = np.mean([np.abs(d - t).mean() for _, d, t in rows])
    assert reported < 0.7 * detected
    raw = GlomotTracker(GlomotSettings(reported_box="detection"), model=shipped)
    for r, d, _ in _run(raw, 30.0, 20):
        np.testing.assert_allclose(r, d, atol=1e-6)


def test_across_long_gaps_the_box_is_reported_as_detected(shipped):
    tracker = GlomotTracker(GlomotSettings(smoothing_max_gap_s=0.1), model=shipped)
    rows = _run(tracker, 3.0, 12)  # 0.33 s between keyframes
    assert len(rows) >= 10
    for r, d, _ in rows:
        np.testing.assert_allclose(r, d, atol=1e-6)


def test_the_box_filter_survives_save_and_restore(shipped):
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    _run(tracker, 30.0, 20)
    document = json.loads(json.dumps(state_to_dict(tracker)))
    assert all(len(t["smoothed"][0]) == 8 for t in document["active"])
    restored = GlomotTracker(GlomotSettings(), state_from_dict(document, "image"), shipped)
    a = _run(tracker, 30.0, 10, start=20)
    b = _run(restored, 30.0, 10, start=20)
    assert len(a) == len(b) == 10
    for (ra, _, _), (rb, _, _) in zip(a, b, strict=True):
        np.testing.assert_allclose(ra, rb)


def test_a_track_restored_without_a_filter_gets_one_at_its_next_match(shipped):
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    _run(tracker, 30.0, 10)
    document = json.loads(json.dumps(state_to_dict(tracker)))
    for track in document["active"] + document["pool"]:
        del track["smoothed"]  # a state file written before the filter existed
    restored = GlomotTracker(GlomotSettings(), state_from_dict(document, "image"), shipped)
    assert all(t.smoothed is None for t in restored.tracks)
    _run(restored, 30.0, 2, start=10)
    assert all(t.smoothed is not None for t in restored.state.active)
