"""Every tracker the harness can run, behind one interface: boxes and scores in, boxes and IDs
out."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from fleetsight.common.errors import ConfigError

from ..deepsort.observation import observations_from_boxes
from ..deepsort.spaces import boxes_xyxy as boxes_xyxy_of
from ..deepsort.tracker import DeepSortTracker
from ..glomot.network import load_weights
from ..glomot.tracker import GlomotTracker, reported_xyxy
from ..peers import PEERS, make_peer
from .settings import DeepSortBenchmarkSettings

OURS = ("deepsort", "glomot")
TRACKER_NAMES = OURS + tuple(PEERS)


class BoxTracker(Protocol):
    def update(self, boxes_xyxy: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """boxes (N, 4) pixels and scores (N,) of one frame -> reported boxes (K, 4) and IDs
        (K,)."""


class DeepSortBoxes:
    """Our DeepSORT on image boxes, class-agnostic; reports confirmed tracks matched this frame."""

    def __init__(self, frame_rate: float, settings: DeepSortBenchmarkSettings) -> None:
        self._tracker = DeepSortTracker(settings.tracker)
        self._frame_rate = frame_rate
        self._min_score = settings.min_score
        self._reported_box = settings.reported_box
        self._frame = 0

    def update(self, boxes_xyxy: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        keep = scores >= self._min_score
        observations, _ = observations_from_boxes(
            boxes_xyxy[keep], np.minimum(np.maximum(scores[keep], 0.0), 1.0)
        )
        self._tracker.step(
            self._frame, self._frame / self._frame_rate, observations, messages=False
        )
        self._frame += 1
        # Read the track records directly: boxes and IDs are all the harness needs.
        reported = [t for t in self._tracker.tracks if t.is_confirmed and t.time_since_update == 0]
        if self._reported_box == "detection":
            boxes = np.array([t.last_box_xyxy for t in reported], dtype=float).reshape(-1, 4)
        elif reported:
            boxes = boxes_xyxy_of(np.stack([t.mean[:4] for t in reported]))
        else:
            boxes = np.zeros((0, 4))
        return boxes, np.array([t.track_id for t in reported], dtype=int)


class GlomotBoxes:
    """GLoMOT on image boxes, class-agnostic; reports confirmed tracks matched this frame (their
    reported box: smoothed, or the detection's with reported_box detection)."""

    def __init__(self, frame_rate: float, settings: DeepSortBenchmarkSettings) -> None:
        self._tracker = GlomotTracker(settings.glomot, model=load_weights(settings.glomot.weights))
        self._frame_rate = frame_rate
        self._min_score = settings.min_score
        self._image_height: float | None = None
        self._frame = 0

    def set_image_size(self, width: int, height: int) -> None:
        """The harness tells the sequence's image size (pseudo-depth's D_pos needs the height)."""
        self._image_height = float(height)

    def update(self, boxes_xyxy: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        keep = scores >= self._min_score
        observations, _ = observations_from_boxes(
            boxes_xyxy[keep], np.minimum(np.maximum(scores[keep], 0.0), 1.0)
        )
        self._tracker.step(
            self._frame,
            self._frame / self._frame_rate,
            observations,
            image_height=self._image_height,
            messages=False,
        )
        self._frame += 1
        reported = [t for t in self._tracker.tracks if t.confirmed and t.time_since_update == 0]
        boxes = np.array([reported_xyxy(t) for t in reported], dtype=float).reshape(-1, 4)
        return boxes, np.array([t.track_id for t in reported], dtype=int)


def make_box_tracker(
    name: str, frame_rate: float, settings: DeepSortBenchmarkSettings | None = None
) -> BoxTracker:
    if name == "deepsort":
        return DeepSortBoxes(frame_rate, settings or DeepSortBenchmarkSettings())
    if name == "glomot":
        return GlomotBoxes(frame_rate, settings or DeepSortBenchmarkSettings())
    if name in PEERS:
        return make_peer(name, frame_rate)
    raise ConfigError(f"unknown tracker {name!r}: expected one of {', '.join(TRACKER_NAMES)}")
