"""The box a GLoMOT track reports in image space: its detections smoothed by a Kalman filter.

The network associates on the raw detections (its features are the detections', as trained);
what the track *reports* may be better than its latest detection: a detector's box jitters from
frame to frame, and a constant-velocity filter over (cx, cy, aspect, height) averages that
jitter away where frames come fast, while trusting each new box more the longer the gap (its
process noise grows with the seconds elapsed). DeepSORT reports its filtered box for the same
reason (docs/tracker.md: `reported_box`); the filter and its noise figures are DeepSORT's image
space (deepsort/spaces.py, ImageSpaceSettings), so both trackers smooth alike.
"""

from __future__ import annotations

import numpy as np

from ..deepsort.settings import ImageSpaceSettings
from ..deepsort.spaces import ImageSpace


class BoxSmoother:
    """Filter states as (mean (8,), covariance (8, 8)) pairs, one per track."""

    def __init__(self, settings: ImageSpaceSettings | None = None) -> None:
        self._space = ImageSpace(settings or ImageSpaceSettings())

    def start(self, box: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state of a track born at box (4,) (cx, cy, w, h) px."""
        measurement = _measurement(box)
        std = self._space.measurement_std(measurement[None, :])[0]
        return self._space.kalman.initiate(
            measurement, std, self._space.initial_velocity_std(measurement)
        )

    def update_many(
        self,
        states: list[tuple[np.ndarray, np.ndarray]],
        boxes: np.ndarray,
        dt_s: np.ndarray,
        min_matches: int = 3,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Every state advanced its dt_s (K,) seconds (> 0), shifted by the camera's motion and
        corrected by its detection boxes (K, 4).

        The camera's motion is the median of the detections' offsets from their predicted
        centres (min_matches or more pairs, else none): a panning camera moves every box alike,
        which a filter that did not know it would read as lag (as DeepSORT's camera motion
        compensation)."""
        if not states:
            return []
        kalman = self._space.kalman
        means = np.stack([m for m, _ in states])
        covariances = np.stack([c for _, c in states])
        # One batched prediction per distinct interval: the tracks seen at the last keyframe
        # share theirs; only pool returns differ.
        for dt in np.unique(dt_s):
            rows = np.flatnonzero(dt_s == dt)
            means[rows], covariances[rows] = kalman.predict_many(
                means[rows], covariances[rows], self._space.acceleration_std(means[rows]), float(dt)
            )
        measurements = np.stack([_measurement(box) for box in boxes])
        if len(states) >= min_matches:
            means[:, :2] += np.median(measurements[:, :2] - means[:, :2], axis=0)
        means, covariances = kalman.update_many(
            means, covariances, measurements, self._space.measurement_std(measurements)
        )
        return list(zip(means, covariances, strict=True))


def smoothed_box(mean: np.ndarray) -> np.ndarray:
    """(4,) (cx, cy, w, h) of a filter mean (8,) (cx, cy, aspect, height, rates)."""
    cx, cy, aspect, height = (float(v) for v in mean[:4])
    height = max(height, 1.0)
    return np.array([cx, cy, max(aspect, 1e-3) * height, height])


def _measurement(box: np.ndarray) -> np.ndarray:
    cx, cy, w, h = (float(v) for v in box)
    return np.array([cx, cy, w / max(h, 1e-6), h])
