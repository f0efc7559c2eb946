"""A bounded in-memory history of tracks, for /v1/tracks/{id}/history and /v1/poses/at.

Each track of each TrackSet becomes one compact sample (time, state, pose, box, velocity; no
covariance, which is what makes a set large). Samples leave when older than ``window_s`` (by their
capture time against the wall clock) or when more than ``max_samples`` are held, whatever the
window says, so a publisher flooding the gateway cannot grow it without limit. A track is keyed by
(camera_id, track_id): each camera's tracker numbers its own tracks.

``pose_at`` interpolates on SE(3): translation linearly, rotation by quaternion slerp, between the
last sample at or before the instant and the first one after it.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from fleetsight.proto.messages import TrackSet

TrackKey = tuple[str, int]


@dataclass(frozen=True, slots=True)
class TrackSample:
    """One track in one TrackSet, as the history keeps it."""

    capture_ns: int
    camera_id: str
    frame_id: str
    track_id: int
    class_id: int
    class_name: str
    state: str
    translation_m: tuple[float, float, float] | None
    rotation_xyzw: tuple[float, float, float, float] | None
    box_xyxy: tuple[float, ...] | None
    linear_mps: tuple[float, ...] | None

    def as_json(self) -> dict[str, Any]:
        pose = None
        if self.translation_m is not None and self.rotation_xyzw is not None:
            pose = {
                "translation_m": list(self.translation_m),
                "rotation_xyzw": list(self.rotation_xyzw),
            }
        return {
            "capture_ns": self.capture_ns,
            "camera_id": self.camera_id,
            "frame_id": self.frame_id,
            "class_id": self.class_id,
            "class_name": self.class_name,
            "state": self.state,
            "pose": pose,
            "box_xyxy": list(self.box_xyxy) if self.box_xyxy is not None else None,
            "linear_mps": list(self.linear_mps) if self.linear_mps is not None else None,
        }


@dataclass(frozen=True)
class PoseAt:
    """A track's pose at an instant, between two samples (the same one twice on an exact hit)."""

    before: TrackSample
    after: TrackSample
    translation_m: list[float]
    rotation_xyzw: list[float]


class TrackHistory:
    """Written by the bridge's worker thread, read by request handlers: one lock guards it."""

    def __init__(self, window_s: float = 300.0, max_samples: int = 200_000) -> None:
        self.window_ns = int(window_s * 1e9)
        self.max_samples = max_samples
        self._lock = threading.Lock()
        self._order: deque[TrackKey] = deque()
        self._tracks: dict[TrackKey, deque[TrackSample]] = {}
        self.out_of_order = 0
        """Samples refused because they were older than their track's newest."""

    def put(self, tracks: TrackSet, now_ns: int) -> None:
        if self.max_samples == 0 or self.window_ns == 0:
            return
        with self._lock:
            for track in tracks.tracks:
                key = (tracks.camera_id, track.track_id)
                samples = self._tracks.setdefault(key, deque())
                if samples and samples[-1].capture_ns >= tracks.capture_ns:
                    self.out_of_order += 1
                    continue
                samples.append(_sample(tracks, track))
                self._order.append(key)
            self._evict(now_ns)

    def _evict(self, now_ns: int) -> None:
        """Oldest first (arrival order): each key in _order names its track's oldest sample."""
        oldest_kept = now_ns - self.window_ns
        while self._order:
            key = self._order[0]
            samples = self._tracks[key]
            if len(self._order) <= self.max_samples and samples[0].capture_ns >= oldest_kept:
                break
            self._order.popleft()
            samples.popleft()
            if not samples:
                del self._tracks[key]

    def __len__(self) -> int:
        with self._lock:
            return len(self._order)

    def samples(self, track_id: int, since_ns: int, until_ns: int) -> list[TrackSample]:
        """Every sample of tracks numbered ``track_id`` (any camera) with since <= t <= until,
        by time."""
        with self._lock:
            found = [
                sample
                for (_, number), samples in self._tracks.items()
                if number == track_id
                for sample in _between(samples, since_ns, until_ns)
            ]
        return sorted(found, key=lambda s: (s.capture_ns, s.camera_id))

    def poses_at(self, t_ns: int) -> list[PoseAt]:
        """Every track with a pose on both sides of ``t_ns`` (or exactly at it), interpolated."""
        with self._lock:
            brackets = [_bracket(samples, t_ns) for samples in self._tracks.values()]
        return [_interpolate(before, after, t_ns) for before, after in filter(None, brackets)]


def _sample(tracks: TrackSet, track: Any) -> TrackSample:
    pose, velocity = track.pose, track.velocity
    return TrackSample(
        capture_ns=tracks.capture_ns,
        camera_id=tracks.camera_id,
        frame_id=tracks.frame_id,
        track_id=track.track_id,
        class_id=track.class_id,
        class_name=track.class_name,
        state=track.state,
        translation_m=tuple(pose.translation_m) if pose is not None else None,
        rotation_xyzw=tuple(pose.rotation_xyzw) if pose is not None else None,
        box_xyxy=tuple(track.box_xyxy) if track.box_xyxy is not None else None,
        linear_mps=tuple(velocity.linear_mps) if velocity is not None else None,
    )


def _between(samples: deque[TrackSample], since_ns: int, until_ns: int) -> list[TrackSample]:
    return [s for s in samples if since_ns <= s.capture_ns <= until_ns]


def _bracket(samples: deque[TrackSample], t_ns: int) -> tuple[TrackSample, TrackSample] | None:
    """The samples with a pose just before (or at) and just after ``t_ns``."""
    posed = [s for s in samples if s.translation_m is not None]
    times = [s.capture_ns for s in posed]
    index = bisect.bisect_right(times, t_ns)
    if index == 0:
        return None
    before = posed[index - 1]
    if before.capture_ns == t_ns:
        return before, before
    if index == len(posed):
        return None
    return before, posed[index]


def _interpolate(before: TrackSample, after: TrackSample, t_ns: int) -> PoseAt:
    assert before.translation_m is not None and after.translation_m is not None
    assert before.rotation_xyzw is not None and after.rotation_xyzw is not None
    span = after.capture_ns - before.capture_ns
    u = 0.0 if span == 0 else (t_ns - before.capture_ns) / span
    translation = [
        a + u * (b - a) for a, b in zip(before.translation_m, after.translation_m, strict=True)
    ]
    return PoseAt(before, after, translation, slerp(before.rotation_xyzw, after.rotation_xyzw, u))


def slerp(q0: tuple[float, ...], q1: tuple[float, ...], u: float) -> list[float]:
    """Spherical linear interpolation of unit quaternions (x, y, z, w) at u in [0, 1], along the
    shorter arc (q and -q are the same rotation)."""
    a = _normalised(q0)
    b = _normalised(q1)
    dot = sum(x * y for x, y in zip(a, b, strict=True))
    if dot < 0.0:
        b, dot = [-x for x in b], -dot
    if dot > 0.9995:  # nearly the same rotation: the lerp is exact to 1e-7 and never divides by 0
        return _normalised([x + u * (y - x) for x, y in zip(a, b, strict=True)])
    theta = math.acos(min(dot, 1.0))
    s0 = math.sin((1.0 - u) * theta) / math.sin(theta)
    s1 = math.sin(u * theta) / math.sin(theta)
    return [s0 * x + s1 * y for x, y in zip(a, b, strict=True)]


def _normalised(q: tuple[float, ...] | list[float]) -> list[float]:
    norm = math.sqrt(sum(x * x for x in q)) or 1.0
    return [x / norm for x in q]
