"""Tracker service: PoseSet in, TrackSet out on fleetsight/<camera>/tracks."""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

from fleetsight.common.codec import decode_message
from fleetsight.common.errors import MessageRejected
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import PoseSet, TrackSet

from .config import TrackerSettings
from .nearest import NAME, NearestNeighbourTracker, Observation, frame_interval_s

SERVICE = "tracker"


@dataclass
class _Stream:
    tracker: NearestNeighbourTracker
    last_seq: int | None = None
    last_capture_ns: int | None = None


class TrackerService:
    """One tracker per camera; track IDs come from one counter, unique across cameras."""

    def __init__(self, runtime: ServiceRuntime, settings: TrackerSettings) -> None:
        self.runtime = runtime
        self.settings = settings
        self._ids = itertools.count(1)
        self._streams: dict[str, _Stream] = {}

    def run(self) -> None:
        self.runtime.consume("poses", self.settings.cameras, self.handle)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        poses = decode_message(sample.payload, PoseSet)
        stream = self._stream(poses.camera_id)
        self._check_order(stream, poses)
        frame = "world" if all(p.world is not None for p in poses.poses) else "camera"
        dt_s = frame_interval_s(
            stream.last_capture_ns, poses.capture_ns, self.settings.default_frame_interval_s
        )
        tracks = stream.tracker.update([Observation.from_pose(p, frame) for p in poses.poses], dt_s)
        stream.last_seq, stream.last_capture_ns = poses.seq, poses.capture_ns
        message = TrackSet(
            camera_id=poses.camera_id, seq=poses.seq, capture_ns=poses.capture_ns,
            stages=poses.stages, tracker=NAME, frame_id=frame, tracks=tracks,
        ).with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(poses.camera_id, "tracks"), message)
        self.runtime.record_output(message, start_ns)

    def _stream(self, camera_id: str) -> _Stream:
        if camera_id not in self._streams:
            tracker = NearestNeighbourTracker(self.settings.algorithm, lambda: next(self._ids))
            self._streams[camera_id] = _Stream(tracker)
        return self._streams[camera_id]

    @staticmethod
    def _check_order(stream: _Stream, poses: PoseSet) -> None:
        """Refuse repeats and stale frames; a lower seq captured later is a restarted camera."""
        if stream.last_seq is None or stream.last_capture_ns is None:
            return
        if poses.seq == stream.last_seq and poses.capture_ns == stream.last_capture_ns:
            raise MessageRejected(f"frame {poses.seq} seen already", reason="duplicate")
        if poses.capture_ns <= stream.last_capture_ns:
            raise MessageRejected(
                f"frame {poses.seq} captured before frame {stream.last_seq}", reason="out_of_order"
            )
