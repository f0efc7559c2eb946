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
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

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
from .glomot import state as glomot_state
from .glomot.network import SMPNet, load_weights
from .glomot.settings import GlomotSettings
from .glomot.tracker import GlomotState, GlomotTracker
from .nearest import NearestNeighbourTracker, frame_interval_s
from .nearest import Observation as FloorObservation
from .settings import AutoSettings, NearestNeighbourSettings, TrackerSettings
from .state_io import TrackerStateError, state_from_dict, state_to_dict

SERVICE = "tracker"
STATE_FORMAT = "fleetsight.tracker-service-state.v1"
log = logging.getLogger("fleetsight.tracker")
_SavedState = TypeVar("_SavedState", TrackerState, GlomotState)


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
        self._streams: CameraTable[_Stream] = CameraTable.from_settings(self.ingress.settings)
        self._ids = TrackIdAllocator()
        self._details: dict[str, str] = {}
        self._next_save = time.monotonic() + settings.state_save_period_s
        self._deepsort: DeepSortSettings | None = None
        if isinstance(settings.algorithm, DeepSortSettings):
            self._deepsort = settings.algorithm.model_copy(
                update={"state_space": "world" if settings.input == "poses" else "image"}
            )
            self._restore(self._deepsort)
        self._glomot: GlomotSettings | None = None
        self._glomot_model: SMPNet | None = None
        self._auto: AutoSettings | None = None
        space = {"state_space": "world" if settings.input == "poses" else "image"}
        if isinstance(settings.algorithm, AutoSettings):
            # Both ready for every camera; nothing is saved (a restart measures the rate again).
            self._auto = settings.algorithm
            self._deepsort = settings.algorithm.deepsort.model_copy(update=space)
            self._glomot = settings.algorithm.glomot.model_copy(update=space)
            self._glomot_model = load_weights(self._glomot.weights)
        if isinstance(settings.algorithm, GlomotSettings):
            self._glomot = settings.algorithm.model_copy(update=space)
            # A weight file that does not fit the feature layout stops the service here, with
            # the reason (GlomotWeightsError), not at its first frame.
            self._glomot_model = load_weights(self._glomot.weights)
            self._restore_glomot()

    def run(self) -> None:
        try:
            self.runtime.consume(self.settings.input, self.settings.cameras, self.handle)
        finally:
            self._save()

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        message: PoseSet | DetectionSet = self.ingress.message(sample, self._input_type)
        stream = self._stream(message.camera_id)
        tracker = stream.name  # before the step: auto may switch after it
        tracks = stream.step(message, self.runtime)
        out = TrackSet(
            camera_id=message.camera_id,
            seq=message.seq,
            capture_ns=message.capture_ns,
            stages=message.stages,
            tracker=tracker,
            frame_id=self._frame_id,
            tracks=tracks,
        ).with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(message.camera_id, "tracks"), out)
        self.runtime.record_output(out, start_ns)
        if time.monotonic() >= self._next_save:
            self._next_save = time.monotonic() + self.settings.state_save_period_s
            self._save()

    def _stream(self, camera_id: str) -> _Stream:
        return self._streams.use(camera_id, lambda: self._new_stream(camera_id))

    def _new_stream(self, camera_id: str) -> _Stream:
        algorithm = self.settings.algorithm
        if self._auto is not None:
            return _AutoStream(self, camera_id, self._auto)
        if self._glomot is not None:
            return self.new_glomot()
        if self._deepsort is not None:
            return self.new_deepsort()
        assert isinstance(algorithm, NearestNeighbourSettings)  # the settings' other choice
        return _NearestStream(
            NearestNeighbourTracker(algorithm, self._ids),
            self.settings.default_frame_interval_s,
            self._new_clock(),
        )

    def _new_clock(self) -> FrameClock:
        return FrameClock(resync_after_frames=self.settings.clock_resync_frames)

    # -- state file -------------------------------------------------------------------------

    def _new_glomot(self, state: GlomotState) -> GlomotTracker:
        assert self._glomot is not None and self._glomot_model is not None
        return GlomotTracker(self._glomot, state, self._glomot_model)

    def new_deepsort(self) -> _DeepSortStream:
        assert self._deepsort is not None
        state = TrackerState(ids=self._ids, clock=self._new_clock())
        return _DeepSortStream(DeepSortTracker(self._deepsort, state))

    def new_glomot(self) -> _GlomotStream:
        return _GlomotStream(self._new_glomot(GlomotState(ids=self._ids, clock=self._new_clock())))

    def describe(self, camera_id: str, line: str) -> None:
        """One line per camera in the service status's detail (auto's choice)."""
        self._details[camera_id] = line
        self.runtime.detail = "; ".join(f"{c}: {d}" for c, d in sorted(self._details.items()))

    def _save(self) -> None:
        if self._auto is not None:
            return
        if self.settings.state_file is None or (self._deepsort is None and self._glomot is None):
            return
        cameras: dict[str, object] = {}
        for camera, running in self._streams.snapshot().items():
            if isinstance(running, _DeepSortStream):
                cameras[camera] = state_to_dict(running.tracker)
            elif isinstance(running, _GlomotStream):
                cameras[camera] = glomot_state.state_to_dict(running.tracker)
        document = {"format": STATE_FORMAT, "cameras": cameras}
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
        states = self._read_states(lambda data: state_from_dict(data, deepsort))
        for camera, state in states.items():
            self._streams.restore(camera, _DeepSortStream(DeepSortTracker(deepsort, state)))
        if states:
            tracks = sum(len(s.tracks) for s in states.values())
            log.info("restored %d tracks of %d cameras (DeepSORT)", tracks, len(states))

    def _restore_glomot(self) -> None:
        assert self._glomot is not None
        space = self._glomot.state_space
        states = self._read_states(lambda data: glomot_state.state_from_dict(data, space))
        for camera, state in states.items():
            self._streams.restore(camera, _GlomotStream(self._new_glomot(state)))
        if states:
            log.info("restored GLoMOT tracks of %d cameras", len(states))

    def _read_states(self, parse: Callable[[Any], _SavedState]) -> dict[str, _SavedState]:
        """Every camera's saved state, sharing this service's ID allocator, clocks checked; {}
        without a state file. A bad file costs the old IDs, not the service: start fresh and
        say why."""
        if self.settings.state_file is None or not Path(self.settings.state_file).exists():
            return {}
        path = Path(self.settings.state_file)
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
            if document.get("format") != STATE_FORMAT:
                raise TrackerStateError(
                    f"format {document.get('format')!r} is not {STATE_FORMAT!r}"
                )
            states = {camera: parse(data) for camera, data in document["cameras"].items()}
        except (
            OSError,
            ValueError,
            KeyError,
            AttributeError,
            TrackerStateError,
            glomot_state.GlomotStateError,
        ) as error:
            log.warning("ignoring tracker state %s: %s", path, error)
            return {}
        self._ids.next_id = max([state.ids.next_id for state in states.values()], default=1)
        for camera, state in states.items():
            state.ids = self._ids
            self._restore_clock(camera, state.clock)
        log.info("read the tracker state of %d cameras from %s", len(states), path)
        return states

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


class _AutoStream:
    """auto: DeepSORT while the first frames measure the keyframe rate, then GLoMOT below
    glomot_below_hz (its tracks start afresh: the two keep different states), else DeepSORT.

    The rate is measured on, over the last measure_frames frames: a stream whose rate changes
    (its first frames come while the detector warms up; the machine's load changes) switches once
    the rate is clearly on the other side, SWITCH_MARGIN beyond the threshold, so that a rate near
    the threshold does not flap between the two."""

    SWITCH_MARGIN = 0.1

    def __init__(self, service: TrackerService, camera_id: str, settings: AutoSettings) -> None:
        self.service, self.camera_id, self.settings = service, camera_id, settings
        self.inner: _DeepSortStream | _GlomotStream = service.new_deepsort()
        self.captures: list[int] = []
        self.decided = False
        service.describe(camera_id, "deepsort (measuring the keyframe rate)")

    @property
    def name(self) -> str:
        return self.inner.name

    def step(self, message: PoseSet | DetectionSet, runtime: ServiceRuntime) -> list[Track]:
        tracks = self.inner.step(message, runtime)  # refuses bad frames before they are timed
        self.captures.append(message.capture_ns)
        del self.captures[: -self.settings.measure_frames]
        if len(self.captures) >= self.settings.measure_frames:
            self._decide()
        return tracks

    def _decide(self) -> None:
        intervals = sorted(b - a for a, b in zip(self.captures, self.captures[1:], strict=False))
        median_s = intervals[len(intervals) // 2] / 1e9
        rate_hz = 1.0 / median_s if median_s > 0 else float("inf")
        threshold = self.settings.glomot_below_hz
        on_glomot = self.inner.name == "glomot"
        if self.decided:  # a switch needs the rate clearly across, and starts tracks afresh
            margin = threshold * self.SWITCH_MARGIN
            if on_glomot and rate_hz < threshold + margin:
                return
            if not on_glomot and rate_hz >= threshold - margin:
                return
        self.decided = True
        if rate_hz < threshold:
            if not on_glomot:
                self.inner = self.service.new_glomot()
            line = f"glomot (keyframes {rate_hz:.1f} Hz < {threshold:g} Hz)"
        else:
            if on_glomot:
                self.inner = self.service.new_deepsort()
            line = f"deepsort (keyframes {rate_hz:.1f} Hz >= {threshold:g} Hz)"
        self.service.describe(self.camera_id, line)
        log.info("camera %s: %s", self.camera_id, line)


class _GlomotStream:
    name = "glomot"

    def __init__(self, tracker: GlomotTracker) -> None:
        self.tracker = tracker

    def step(self, message: PoseSet | DetectionSet, runtime: ServiceRuntime) -> list[Track]:
        height: float | None = None
        if isinstance(message, PoseSet):
            observations, refused = build_observations(message.poses, Observation.from_pose)
        else:
            observations, refused = build_observations(
                message.detections, Observation.from_detection
            )
            height = float(message.image_height)
        result = self.tracker.step(
            message.seq, message.capture_ns / 1e9, observations, image_height=height
        )
        if result.frame_rejected is not None:
            raise MessageRejected(
                f"frame {message.seq} of {message.camera_id}", reason=result.frame_rejected
            )
        for reason, count in (refused + Counter(result.observations_rejected)).items():
            runtime.counters.record_rejected(reason, count)
        return result.tracks


class _DeepSortStream:
    name = "deepsort"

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

    name = "nearest_neighbour"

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


_Stream = _DeepSortStream | _NearestStream | _GlomotStream | _AutoStream
