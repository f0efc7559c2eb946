"""Adapters: roboflow `trackers` (SORT, ByteTrack, OC-SORT) and supervision 0.30's ByteTrack.

Each runs with its package defaults; only the frame rate is set to the sequence's, as a user
would run it. Input boxes (N, 4) [x1, y1, x2, y2] pixels with scores (N,); output the boxes
(K, 4) the peer reports this frame with their IDs (K,), immature tracks (ID -1) left out.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fleetsight.common.errors import FleetSightError

INSTALL_HINT = (
    "pip install --no-deps trackers==2.6.1 supervision==0.30.9 pydeprecate==0.13.0 "
    "&& pip install requests==2.34.2 defusedxml==0.7.1 rich==15.0.0 tqdm==4.70.1"
)


class PeerUnavailable(FleetSightError):
    """A peer tracker's package is not installed (or not the version that has it)."""


class SupervisionPeer:
    """Wraps any tracker that maps sv.Detections to sv.Detections with tracker_id."""

    def __init__(self, update: Callable[[Any], Any], supervision: Any) -> None:
        self._update = update
        self._sv = supervision

    def update(self, boxes_xyxy: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        detections = self._sv.Detections(
            xyxy=boxes_xyxy.astype(np.float32).reshape(-1, 4),
            confidence=scores.astype(np.float32),
            class_id=np.zeros(len(scores), dtype=int),
        )
        tracked = self._update(detections)
        ids = np.asarray(tracked.tracker_id if tracked.tracker_id is not None else [], dtype=int)
        boxes = np.asarray(tracked.xyxy, dtype=float).reshape(-1, 4)
        mature = ids >= 0
        return boxes[mature], ids[mature]


def _supervision() -> Any:
    try:
        import supervision
    except ImportError as error:
        raise PeerUnavailable(f"peer trackers need supervision: {INSTALL_HINT}") from error
    return supervision


def _trackers_peer(class_name: str) -> Callable[[float], SupervisionPeer]:
    def build(frame_rate: float) -> SupervisionPeer:
        supervision = _supervision()
        try:
            import trackers
        except ImportError as error:
            raise PeerUnavailable(
                f"peer {class_name} needs the trackers package: {INSTALL_HINT}"
            ) from error
        tracker = getattr(trackers, class_name)(frame_rate=frame_rate)
        return SupervisionPeer(tracker.update, supervision)

    return build


def _supervision_bytetrack(frame_rate: float) -> SupervisionPeer:
    supervision = _supervision()
    if not hasattr(supervision, "ByteTrack"):
        raise PeerUnavailable(
            f"supervision {supervision.__version__} has no ByteTrack (dropped in 0.31): "
            f"{INSTALL_HINT}"
        )
    # supervision takes an integer frame rate; a 7 fps sequence at gap 2 becomes 3.5 -> rounded.
    tracker = supervision.ByteTrack(frame_rate=max(1, round(frame_rate)))
    return SupervisionPeer(tracker.update_with_detections, supervision)


PEERS: dict[str, Callable[[float], SupervisionPeer]] = {
    "sort": _trackers_peer("SORTTracker"),
    "bytetrack": _trackers_peer("ByteTrackTracker"),
    "ocsort": _trackers_peer("OCSORTTracker"),
    "sv-bytetrack": _supervision_bytetrack,
}


def make_peer(name: str, frame_rate: float) -> SupervisionPeer:
    if name not in PEERS:
        raise PeerUnavailable(f"unknown peer {name!r}: expected one of {', '.join(PEERS)}")
    return PEERS[name](frame_rate)
