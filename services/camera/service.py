"""Camera service: reads a source at its frame rate, publishes frames on fleetsight/<id>/frame."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import zenoh

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.frames import encode_frame
from fleetsight.common.runtime import ServiceRuntime
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.proto import keys
from fleetsight.proto.messages import FrameHeader

from .calibration import effective_calibration
from .settings import CameraSettings
from .sources.base import FrameSource

SERVICE = "camera"


def make_source(settings: CameraSettings, robot: SimpleRobotModel) -> FrameSource:
    """The source its `type` names (imported here: only the chosen one's dependencies load)."""
    source = settings.source
    if source.type == "synthetic":
        from .sources.synthetic import SyntheticSource

        return SyntheticSource(source, settings.calibration or CameraCalibration(), robot)
    if source.type == "sim":
        from .sources.sim import SimSource

        return SimSource(source, settings.id)
    if source.type == "video":
        from .sources.files import VideoSource

        return VideoSource(source)
    if source.type == "images":
        from .sources.files import ImagesSource

        return ImagesSource(source)
    if source.type == "device":
        from .sources.device import DeviceSource

        return DeviceSource(source)
    from .sources.device import RealSenseSource

    return RealSenseSource(source)


@dataclass(frozen=True)
class StartCondition:
    """What must be alive on Zenoh before the first frame (a file source's FileStartSettings,
    resolved by fleetsight.runner), waited for at most timeout_s."""

    wait_for: tuple[str, ...]
    timeout_s: float


def _has_subscribers(publisher: zenoh.Publisher) -> bool:
    # zenoh's stub says matching_status is a bool; it is a MatchingStatus with `.matching`.
    status: object = publisher.matching_status
    return bool(getattr(status, "matching", status))


class CameraService:
    """Paces a FrameSource to its frame rate; reports when it cannot keep up. With a start
    condition, the first frame waits for it."""

    def __init__(
        self,
        runtime: ServiceRuntime,
        settings: CameraSettings,
        source: FrameSource,
        *,
        start: StartCondition | None = None,
    ) -> None:
        self.runtime = runtime
        self.settings = settings
        self.source = source
        self.start = start
        self._key = keys.data_key(settings.id, "frame")
        self._truth_key = keys.data_key(settings.id, "groundtruth")
        self._seq = 0
        calibration = effective_calibration(settings)
        self._calibrated_size = (
            None if calibration is None else (calibration.width, calibration.height)
        )
        self.size_mismatch: str | None = None
        """Why frames are refused: their size is not the calibration's (None while they agree)."""

    def run(self) -> None:
        self.source.open()  # first: a missing file fails now, not after the wait
        try:
            if self.start is not None and self.start.wait_for:
                self._wait_for(self.start)
            fps = self.source.fps
            period_s = 1.0 / fps
            next_due = time.monotonic()
            while not self.runtime.stopping:
                if not self._publish_next():
                    # Stay alive and reporting: a finished file is not a crash to restart.
                    self.runtime.detail = "source ended"
                    self.runtime.wait_until_stopped()
                    return
                next_due += period_s
                lag_s = time.monotonic() - next_due
                if lag_s > period_s:
                    # Behind by more than a frame: say so and restart the schedule from now
                    # rather than bursting frames to catch up.
                    self.runtime.state = "degraded"
                    self.runtime.detail = f"cannot hold {fps:g} fps"
                    next_due = time.monotonic()
                else:
                    if self.size_mismatch is None:
                        self.runtime.state, self.runtime.detail = "running", ""
                    self.runtime.wait(max(0.0, -lag_s))
        finally:
            self.source.close()

    def _wait_for(self, start: StartCondition) -> None:
        """Until every service in ``start.wait_for`` has a liveliness token and, when the
        detector is waited for, someone subscribes to this camera's frames: a service declares
        its token just before its subscription, and a frame sent in between would be lost."""
        names = ", ".join(start.wait_for)
        camera = self.settings.id
        log = self.runtime.log
        log.info(
            "camera %s: waiting up to %g s for %s to be alive before the first frame",
            camera,
            start.timeout_s,
            names,
        )
        self.runtime.state, self.runtime.detail = "starting", f"waiting for {names}"
        alive: set[tuple[str, str]] = set()
        lock = threading.Lock()

        def on_token(sample: zenoh.Sample) -> None:
            try:
                token = keys.parse_service_key(str(sample.key_expr))
            except ValueError:
                return
            with lock:
                if sample.kind == zenoh.SampleKind.PUT:
                    alive.add(token)
                else:
                    alive.discard(token)

        tokens = self.runtime.session.liveliness().declare_subscriber(
            keys.ALL_ALIVE, on_token, history=True
        )
        frames = self.runtime.publisher(self._key)
        deadline = time.monotonic() + start.timeout_s
        try:
            while not self.runtime.stopping:
                with lock:
                    up = {service for service, _ in alive}
                missing = [service for service in start.wait_for if service not in up]
                if not missing and ("detector" not in start.wait_for or _has_subscribers(frames)):
                    log.info("camera %s: %s alive; starting", camera, names)
                    return
                if time.monotonic() >= deadline:
                    waiting = ", ".join(missing) or "a subscriber to its frames"
                    log.warning(
                        "camera %s: still no %s after %g s; starting anyway (frames they miss "
                        "are lost)",
                        camera,
                        waiting,
                        start.timeout_s,
                    )
                    return
                self.runtime.wait(0.05)
        finally:
            tokens.undeclare()

    def _publish_next(self) -> bool:
        start_ns = time.time_ns()
        frame = self.source.read()
        if frame is None:
            return False
        height, width = frame.image.shape[:2]
        if not self._size_agrees(width, height):
            return True
        header = FrameHeader(
            camera_id=self.settings.id,
            seq=self._seq,
            capture_ns=frame.capture_ns,
            width=width,
            height=height,
            encoding=self.settings.encoding,
        )
        header = header.with_stage(SERVICE, start_ns, time.time_ns())
        payload, encoding, attachment = encode_frame(
            frame.image, header, jpeg_quality=self.settings.jpeg_quality
        )
        self.runtime.publish_bytes(self._key, payload, encoding, attachment)
        if frame.truth is not None:
            truth = frame.truth.model_copy(update={"seq": self._seq})
            self.runtime.publish_message(self._truth_key, truth)
        self.runtime.record_output(header, start_ns)
        self._seq += 1
        return True

    def _size_agrees(self, width: int, height: int) -> bool:
        """Frames of another size than the calibration's would be posed through the wrong
        camera: refuse each (counted), stay up and say why in the status, rather than publish
        them or exit into a restart loop that cannot fix a config."""
        if self._calibrated_size is None or self._calibrated_size == (width, height):
            if self.size_mismatch is not None:
                self.size_mismatch = None
                self.runtime.log.info("frames are %dx%d again, as calibrated", width, height)
            return True
        self.runtime.counters.record_rejected("calibration_size")
        if self.size_mismatch is None:
            calibrated = "{}x{}".format(*self._calibrated_size)
            self.size_mismatch = (
                f"frames are {width}x{height} but the calibration of camera "
                f"{self.settings.id!r} is {calibrated}: set the source's width/height to "
                f"{calibrated}, or calibrate at {width}x{height} "
                "(`fleetsight calibrate intrinsics`, then `calibrate world`)"
            )
            self.runtime.log.error("refusing frames: %s", self.size_mismatch)
        self.runtime.state, self.runtime.detail = "degraded", self.size_mismatch
        return False
