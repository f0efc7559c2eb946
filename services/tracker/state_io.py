"""Save and restore a DeepSORT tracker's state as JSON, so track IDs survive a restart.

The file holds every live track (filter mean and covariance, life cycle, counts, gallery), the
next ID to issue and the last accepted frame. Writing goes to a temporary file renamed over the
target, so a crash mid-write leaves the previous state intact. A file written for another
state space, another format version or holding non-finite numbers is refused with the reason.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from fleetsight.common.errors import FleetSightError

from .deepsort.bookkeeping import FrameClock, TrackIdAllocator
from .deepsort.gallery import AppearanceGallery
from .deepsort.settings import DeepSortSettings
from .deepsort.track import Life, TrackRecord
from .deepsort.tracker import DeepSortTracker, TrackerState
from .kalman import STATE_DIM

FORMAT = "fleetsight.tracker-state.v1"


class TrackerStateError(FleetSightError):
    """A saved tracker state cannot be read or does not fit the tracker being restored."""


def state_to_dict(tracker: DeepSortTracker) -> dict[str, Any]:
    state = tracker.state
    return {
        "format": FORMAT,
        "state_space": tracker.settings.state_space,
        "next_id": state.ids.next_id,
        "last_seq": state.clock.last_seq,
        "last_time_s": state.clock.last_time_s,
        "tracks": [_track_to_dict(track) for track in state.tracks],
    }


def state_from_dict(data: dict[str, Any], settings: DeepSortSettings) -> TrackerState:
    """The TrackerState in ``data``; TrackerStateError naming the problem otherwise."""
    try:
        if data.get("format") != FORMAT:
            raise TrackerStateError(f"state format {data.get('format')!r} is not {FORMAT!r}")
        if data["state_space"] != settings.state_space:
            raise TrackerStateError(
                f"state was saved in the {data['state_space']!r} space, tracker runs in "
                f"{settings.state_space!r}"
            )
        tracks = [_track_from_dict(item, settings.gallery_size) for item in data["tracks"]]
        next_id = int(data["next_id"])
        if tracks and next_id <= max(t.track_id for t in tracks):
            raise TrackerStateError(f"next_id {next_id} would reissue a live track's ID")
        last_time = data["last_time_s"]
        clock = FrameClock(
            last_seq=None if data["last_seq"] is None else int(data["last_seq"]),
            last_time_s=None if last_time is None else _finite(float(last_time), "last_time_s"),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise TrackerStateError(f"tracker state is malformed: {error!r}") from error
    return TrackerState(tracks=tracks, ids=TrackIdAllocator(next_id), clock=clock)


def save_state(tracker: DeepSortTracker, path: str | os.PathLike[str]) -> None:
    """Write the tracker's state to ``path`` atomically."""
    path = Path(path)
    text = json.dumps(state_to_dict(tracker))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except OSError as error:
        raise TrackerStateError(f"cannot write tracker state to {path}: {error}") from error


def load_state(path: str | os.PathLike[str], settings: DeepSortSettings) -> DeepSortTracker:
    """A tracker with the state saved at ``path``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise TrackerStateError(f"cannot read tracker state {path}: {error}") from error
    except json.JSONDecodeError as error:
        raise TrackerStateError(f"tracker state {path} is not JSON: {error}") from error
    if not isinstance(data, dict):
        raise TrackerStateError(f"tracker state {path} must hold a JSON object")
    return DeepSortTracker(settings, state_from_dict(data, settings))


def _track_to_dict(track: TrackRecord) -> dict[str, Any]:
    return {
        "track_id": track.track_id,
        "class_id": track.class_id,
        "class_name": track.class_name,
        "life": track.life.value,
        "mean": track.mean.tolist(),
        "covariance": track.covariance.tolist(),
        "age": track.age,
        "hits": track.hits,
        "time_since_update": track.time_since_update,
        "lost_s": track.lost_s,
        "gallery": [embedding.tolist() for embedding in track.gallery.embeddings],
        "last_box_xyxy": None if track.last_box_xyxy is None else track.last_box_xyxy.tolist(),
        "class_votes": [
            [class_id, track.class_names[class_id], weight]
            for class_id, weight in track.class_votes.items()
        ],
    }


def _track_from_dict(item: dict[str, Any], gallery_size: int) -> TrackRecord:
    mean = _finite_array(item["mean"], (STATE_DIM,), "mean")
    covariance = _finite_array(item["covariance"], (STATE_DIM, STATE_DIM), "covariance")
    life = Life(item["life"])
    if life is Life.DELETED:
        raise TrackerStateError(f"track {item['track_id']} is saved as deleted")
    box = item.get("last_box_xyxy")
    track = TrackRecord(
        track_id=int(item["track_id"]),
        class_id=int(item["class_id"]),
        class_name=str(item["class_name"]),
        mean=mean,
        covariance=covariance,
        gallery=AppearanceGallery(
            gallery_size, [np.asarray(e, dtype=float) for e in item["gallery"]]
        ),
        life=life,
        age=int(item["age"]),
        hits=int(item["hits"]),
        time_since_update=int(item["time_since_update"]),
        # Files written before lost_s existed: the track counts as just seen (it lives on).
        lost_s=_finite(float(item.get("lost_s", 0.0)), "lost_s"),
        last_box_xyxy=None if box is None else _finite_array(box, (4,), "last_box_xyxy"),
    )
    # Files written before class votes existed: the saved class, as if every hit had voted for it.
    for class_id, class_name, weight in item.get("class_votes") or [
        [track.class_id, track.class_name, track.hits]
    ]:
        track.vote_class(int(class_id), str(class_name), _finite(float(weight), "class vote"))
    return track


def _finite_array(values: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != shape:
        raise TrackerStateError(f"{what} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise TrackerStateError(f"{what} holds non-finite numbers")
    return array


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise TrackerStateError(f"{what} is not finite")
    return value
