"""Tracker service: PoseSet (or DetectionSet) in, TrackSet out on fleetsight/<camera>/tracks.

One tracker per camera; track IDs come from one allocator, unique across the service's cameras.
With a state file, DeepSORT's tracks are saved on stop (and periodically) and restored at start.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from collections import Counter
from pathlib import Path

from fleetsight.common.errors import MessageRejected
from fleetsight.common.ingress import CameraTable, Ingress
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet, PoseSet, Track, TrackSet

from .deepsort.bookkeeping import FrameClock, TrackIdAllocator
from .deepsort.observation import Observation, build_observations
from .deepsort.settings import DeepSortSettings
from .deepsort.tracker import DeepSortTracker, TrackerState
from .nearest import NearestNeighbourTracker, frame_interval_s
from .nearest import Observation as FloorObservation
from .settings import NearestNeighbourSettings, TrackerSettings
from .state_io import TrackerStateError, state_from_dict, state_to_dict

SERVICE = "tracker"
STATE_FORMAT = "fleetsight.tracker-service-state.v1"
log = logging.getLogger("fleetsight.tracker")


class TrackerService:
    def __init__(
        self,
        runtime: ServiceRuntime,
        settings: TrackerSettings,
        ingress: IngressSettings | None = None,
    ) -> None:
        self.runtime = runtime
        self.settings = settings
        self.ingress = Ingress(ingress if ingress is not None else IngressSettings())
        self._input_type: type[PoseSet] | type[DetectionSet] = (
            PoseSet if settings.input == "poses" else DetectionSet
        )
        self._frame_id = "world" if settings.input == "poses" else "image"
        # One stream per camera, bounded; a camera silent for the idle timeout is forgotten.
        self._streams: CameraTable[_DeepSortStream | _NearestStream] = CameraTable.from_settings(
            self.ingress.settings
        )
        self._ids = TrackIdAllocator()
        self._next_save = time.monotonic() + settings.state_save_period_s
        self._deepsort: DeepSortSettings | None = None
        if isinstance(settings.algorithm, DeepSortSettings):
            self._deepsort = settings.algorithm.model_copy(
                update={"state_space": "world" if settings.input == "poses" else "image"}
            )
            self._restore(self._deepsort)

    def run(self) -> None:
        try:
            self.runtime.consume(self.settings.input, self.settings.cameras, self.handle)
        finally:
            self._save()

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        message: PoseSet | DetectionSet = self.ingress.message(sample, self._input_type)
        tracks = self._stream(message.camera_id).step(message, self.runtime)
        out = TrackSet(
            camera_id=message.camera_id,
            seq=message.seq,
            capture_ns=message.capture_ns,
            stages=message.stages,
            tracker=self.settings.algorithm.type,
            frame_id=self._frame_id,
            tracks=tracks,
        ).with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(message.camera_id, "tracks"), out)
        self.runtime.record_output(out, start_ns)
        if time.monotonic() >= self._next_save:
            self._next_save = time.monotonic() + self.settings.state_save_period_s
            self._save()

    def _stream(self, camera_id: str) -> _DeepSortStream | _NearestStream:
        return self._streams.use(camera_id, self._new_stream)

    def _new_stream(self) -> _DeepSortStream | _NearestStream:
        clock = FrameClock(resync_after_frames=self.settings.clock_resync_frames)
        algorithm = self.settings.algorithm
        if self._deepsort is not None:
            state = TrackerState(ids=self._ids, clock=clock)
            return _DeepSortStream(DeepSortTracker(self._deepsort, state))
        assert isinstance(algorithm, NearestNeighbourSettings)  # the settings' other choice
        return _NearestStream(
            NearestNeighbourTracker(algorithm, self._ids),
            self.settings.default_frame_interval_s,
            clock,
        )

    # -- state file -------------------------------------------------------------------------

    def _save(self) -> None:
        if self.settings.state_file is None or self._deepsort is None:
            return
        document = {
            "format": STATE_FORMAT,
            "cameras": {
                camera: state_to_dict(stream.tracker)
                for camera, stream in self._streams.snapshot().items()
                if isinstance(stream, _DeepSortStream)  # all of them, with DeepSORT settings
            },
        }
        path = Path(self.settings.state_file)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
            with os.fdopen(handle, "w", encoding="utf-8") as stream:
                json.dump(document, stream)
            os.replace(temporary, path)
        except OSError as error:
            log.warning("cannot save tracker state to %s: %s", path, error)

    def _restore(self, deepsort: DeepSortSettings) -> None:
        if self.settings.state_file is None or not Path(self.settings.state_file).exists():
            return
        path = Path(self.settings.state_file)
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
            if document.get("format") != STATE_FORMAT:
                raise TrackerStateError(
                    f"format {document.get('format')!r} is not {STATE_FORMAT!r}"
                )
            states = {
                camera: state_from_dict(data, deepsort)
                for camera, data in document["cameras"].items()
            }
        except (OSError, ValueError, KeyError, AttributeError, TrackerStateError) as error:
            # A bad state file costs the old IDs, not the service: start fresh and say why.
            log.warning("ignoring tracker state %s: %s", path, error)
            return
        self._ids.next_id = max([state.ids.next_id for state in states.values()], default=1)
        for camera, state in states.items():
            state.ids = self._ids
            self._restore_clock(camera, state.clock)
            self._streams.restore(camera, _DeepSortStream(DeepSortTracker(deepsort, state)))
        log.info(
            "restored %d tracks of %d cameras from %s",
            sum(len(s.tracks) for s in states.values()),
            len(states),
            path,
        )

    def _restore_clock(self, camera: str, clock: FrameClock) -> None:
        """A saved stamp further ahead than the allowed skew cannot be a real capture time (a
        bad message got in before): forget it, or every frame would be refused until the
        clock resynchronises."""
        clock.resync_after_frames = self.settings.clock_resync_frames
        limit_s = time.time() + self.ingress.settings.max_future_skew_s
        if clock.last_time_s is not None and clock.last_time_s > limit_s:
            log.warning(
                "camera %s: restored capture stamp %.3f s is in the future; ignoring it",
                camera,
                clock.last_time_s,
            )
            clock.last_seq, clock.last_time_s = None, None


class _DeepSortStream:
    def __init__(self, tracker: DeepSortTracker) -> None:
        self.tracker = tracker

    def step(self, message: PoseSet | DetectionSet, runtime: ServiceRuntime) -> list[Track]:
        if isinstance(message, PoseSet):
            observations, refused = build_observations(message.poses, Observation.from_pose)
        else:
            observations, refused = build_observations(
                message.detections, Observation.from_detection
            )
        result = self.tracker.step(message.seq, message.capture_ns / 1e9, observations)
        if result.frame_rejected is not None:
            raise MessageRejected(
                f"frame {message.seq} of {message.camera_id}", reason=result.frame_rejected
            )
        for reason, count in (refused + Counter(result.observations_rejected)).items():
            runtime.counters.record_rejected(reason, count)
        return result.tracks


class _NearestStream:
    """The foundation's tracker, for poses on the floor."""

    # Order is checked in seconds like DeepSORT's (FrameClock); this is its largest step.
    _MAX_INTERVAL_S = 10.0

    def __init__(
        self,
        tracker: NearestNeighbourTracker,
        default_frame_interval_s: float,
        clock: FrameClock,
    ) -> None:
        self.tracker = tracker
        self.default_frame_interval_s = default_frame_interval_s
        self.clock = clock
        self.last_capture_ns: int | None = None

    def step(self, message: PoseSet | DetectionSet, runtime: ServiceRuntime) -> list[Track]:
        if not isinstance(message, PoseSet):
            raise MessageRejected("nearest_neighbour tracks poses only", reason="unsupported_input")
        # Repeats and stale frames refused; a lower seq captured later is a restarted camera, a
        # run of frames behind the clock a clock stepped back (then dt falls back to the default).
        self.clock.advance(message.seq, message.capture_ns / 1e9, self._MAX_INTERVAL_S)
        frame = "world" if all(p.world is not None for p in message.poses) else "camera"
        dt_s = frame_interval_s(
            self.last_capture_ns, message.capture_ns, self.default_frame_interval_s
        )
        tracks = self.tracker.update(
            [FloorObservation.from_pose(p, frame) for p in message.poses], dt_s
        )
        self.last_capture_ns = message.capture_ns
        return tracks
