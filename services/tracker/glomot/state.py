"""Save and restore a GLoMOT tracker's state as a JSON-ready dict, so IDs survive a restart.

The dict holds every live track (active and pooled, with box, velocity, embedding and counts),
the next ID, the clock and the stream time. A dict of another format, another state space or
with non-finite numbers is refused with the reason (GlomotStateError).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fleetsight.common.errors import FleetSightError

from ..deepsort.bookkeeping import FrameClock, TrackIdAllocator
from .buffer import GlomotTrack
from .tracker import GlomotState, GlomotTracker

FORMAT = "fleetsight.glomot-state.v1"


class GlomotStateError(FleetSightError):
    """A saved GLoMOT state cannot be read or does not fit the tracker being restored."""


def state_to_dict(tracker: GlomotTracker) -> dict[str, Any]:
    state = tracker.state
    return {
        "format": FORMAT,
        "state_space": tracker.settings.state_space,
        "next_id": state.ids.next_id,
        "last_seq": state.clock.last_seq,
        "last_time_s": state.clock.last_time_s,
        "now_s": state.now_s,
        "image_height": state.image_height,
        "active": [_track_to_dict(t) for t in state.active],
        "pool": [_track_to_dict(t) for t in tracker.pool.nodes],
    }


def state_from_dict(data: dict[str, Any], state_space: str) -> GlomotState:
    """The GlomotState in data; GlomotStateError naming the problem otherwise."""
    try:
        if data.get("format") != FORMAT:
            raise GlomotStateError(f"state format {data.get('format')!r} is not {FORMAT!r}")
        if data["state_space"] != state_space:
            raise GlomotStateError(
                f"state was saved in the {data['state_space']!r} space, tracker runs in "
                f"{state_space!r}"
            )
        active = [_track_from_dict(item) for item in data["active"]]
        pool = [_track_from_dict(item) for item in data["pool"]]
        next_id = int(data["next_id"])
        ids = [t.track_id for t in active + pool]
        if len(set(ids)) != len(ids):
            raise GlomotStateError("two saved tracks share an ID")
        if ids and next_id <= max(ids):
            raise GlomotStateError(f"next_id {next_id} would reissue a live track's ID")
        last_time = data["last_time_s"]
        clock = FrameClock(
            last_seq=None if data["last_seq"] is None else int(data["last_seq"]),
            last_time_s=None if last_time is None else _finite(float(last_time), "last_time_s"),
        )
        return GlomotState(
            active=active,
            pool=pool,
            ids=TrackIdAllocator(next_id),
            clock=clock,
            now_s=_finite(float(data["now_s"]), "now_s"),
            image_height=_finite(float(data["image_height"]), "image_height"),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise GlomotStateError(f"GLoMOT state is malformed: {error!r}") from error


def _track_to_dict(track: GlomotTrack) -> dict[str, Any]:
    return {
        "track_id": track.track_id,
        "class_id": track.class_id,
        "class_name": track.class_name,
        "box": track.box.tolist(),
        "time_s": track.time_s,
        "depth": track.depth,
        "embedding": None if track.embedding is None else track.embedding.tolist(),
        "velocity": track.velocity.tolist(),
        "has_velocity": track.has_velocity,
        "confirmed": track.confirmed,
        "hits": track.hits,
        "age": track.age,
        "time_since_update": track.time_since_update,
        "std": track.std,
        "box_xyxy": None if track.box_xyxy is None else track.box_xyxy.tolist(),
        "yaw": track.yaw,
        "z": track.z,
        "history": [[t, centre.tolist()] for t, centre in track.history],
        "smoothed": None
        if track.smoothed is None
        else [track.smoothed[0].tolist(), track.smoothed[1].tolist()],
    }


def _track_from_dict(item: dict[str, Any]) -> GlomotTrack:
    embedding = item["embedding"]
    box_xyxy = item["box_xyxy"]
    smoothed = item.get("smoothed")
    return GlomotTrack(
        track_id=int(item["track_id"]),
        class_id=int(item["class_id"]),
        class_name=str(item["class_name"]),
        box=_finite_array(item["box"], (4,), "box"),
        time_s=_finite(float(item["time_s"]), "time_s"),
        depth=_finite(float(item["depth"]), "depth"),
        embedding=None
        if embedding is None
        else _finite_array(embedding, (len(embedding),), "embedding"),
        velocity=_finite_array(item["velocity"], (2,), "velocity"),
        has_velocity=bool(item["has_velocity"]),
        confirmed=bool(item["confirmed"]),
        hits=int(item["hits"]),
        age=int(item["age"]),
        time_since_update=int(item["time_since_update"]),
        std=_finite(float(item["std"]), "std"),
        box_xyxy=None if box_xyxy is None else _finite_array(box_xyxy, (4,), "box_xyxy"),
        yaw=_finite(float(item["yaw"]), "yaw"),
        z=_finite(float(item["z"]), "z"),
        history=[
            (_finite(float(t), "history time"), _finite_array(c, (2,), "history centre"))
            for t, c in item.get("history", [])
        ],
        smoothed=None
        if smoothed is None
        else (
            _finite_array(smoothed[0], (8,), "smoothed mean"),
            _finite_array(smoothed[1], (8, 8), "smoothed covariance"),
        ),
    )


def _finite_array(values: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != shape:
        raise GlomotStateError(f"{what} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise GlomotStateError(f"{what} holds non-finite numbers")
    return array


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise GlomotStateError(f"{what} is not finite")
    return value
