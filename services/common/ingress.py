"""The edge of every service: what a sample must satisfy before and right after it is decoded.

* size: each key has a byte limit (IngressSettings.max_bytes); the runtime checks it in the Zenoh
  callback, before the payload is copied, and the handlers check it again (they are also driven
  directly, by tests and `fleetsight bench fuzz`);
* key: a message on ``fleetsight/<camera>/<topic>`` must carry that camera in its payload, so an
  access rule on keys also holds for payloads (``key_mismatch``);
* time: a capture stamp further ahead than ``max_future_skew_s`` is refused (``future_time``): it
  would freeze every stream that orders frames by time;
* frame size: a FrameHeader's width and height are bounded before any pixel is touched;
* per-camera state: CameraTable keeps at most ``max_cameras`` entries and forgets a camera silent
  for ``camera_idle_timeout_s``.

Every refusal is a MessageRejected whose reason the runtime counts in the service's status.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Generic, TypeVar

from fleetsight.proto import keys
from fleetsight.proto.messages import Envelope, FrameHeader, ServiceStatus

from .codec import decode_message
from .errors import (
    FrameDecodeError,
    FrameTooLarge,
    FutureTime,
    KeyMismatch,
    TooLarge,
    TooManyCameras,
)
from .settings import IngressByteLimits, IngressSettings

if TYPE_CHECKING:
    from .runtime import InboundSample

M = TypeVar("M", bound=Envelope)
T = TypeVar("T")


def byte_limits(limits: IngressByteLimits, key: str) -> tuple[int, int]:
    """(payload, attachment) byte limits of a sample on ``key``. Only frames carry an
    attachment; a key that is no data key is held to the status limit."""
    try:
        _, topic = keys.parse_data_key(key)
    except ValueError:
        return limits.status, 0
    if topic == "frame":
        return limits.frame, limits.frame_header
    limit: int = getattr(limits, topic)
    return limit, 0


def check_size(limits: IngressByteLimits, key: str, payload: int, attachment: int) -> None:
    """TooLarge when a sample of ``payload`` and ``attachment`` bytes exceeds its key's limits."""
    payload_limit, attachment_limit = byte_limits(limits, key)
    if payload > payload_limit:
        raise TooLarge(f"{key}: payload of {payload} bytes exceeds the limit of {payload_limit}")
    if attachment > attachment_limit:
        raise TooLarge(
            f"{key}: attachment of {attachment} bytes exceeds the limit of {attachment_limit}"
        )


class Ingress:
    """Decodes a service's inputs under IngressSettings; ``now_ns`` is the wall clock."""

    def __init__(self, settings: IngressSettings, now_ns: Callable[[], int] = time.time_ns) -> None:
        self.settings = settings
        self._now_ns = now_ns

    def message(self, sample: InboundSample, message_type: type[M]) -> M:
        """A data message checked for size, schema, key and capture time."""
        self._check_size(sample)
        message = decode_message(sample.payload, message_type)
        self.check_envelope(sample.key, message)
        return message

    def status(self, sample: InboundSample) -> ServiceStatus:
        """A ServiceStatus whose service and instance are the ones its key names."""
        self._check_size(sample)
        status = decode_message(sample.payload, ServiceStatus)
        try:
            named = keys.parse_service_key(sample.key)
        except ValueError as error:
            raise KeyMismatch(str(error)) from error
        if named != (status.service, status.instance):
            raise KeyMismatch(
                f"status of {status.service}/{status.instance} arrived on {sample.key}"
            )
        return status

    def frame_header(self, sample: InboundSample) -> FrameHeader:
        """A frame sample's FrameHeader, checked like a message and for its pixel size; the
        pixels themselves are not touched."""
        self._check_size(sample)
        if sample.attachment is None:
            raise FrameDecodeError("frame sample has no FrameHeader attachment")
        header = decode_message(sample.attachment, FrameHeader)
        self.check_envelope(sample.key, header)
        self.check_image_size(header.width, header.height, "FrameHeader")
        return header

    def check_image_size(self, width: int, height: int, source: str) -> None:
        if width > self.settings.max_image_width or height > self.settings.max_image_height:
            raise FrameTooLarge(
                f"{source} gives {width}x{height} pixels; the limit is "
                f"{self.settings.max_image_width}x{self.settings.max_image_height}"
            )

    def check_envelope(self, key: str, message: Envelope) -> None:
        """KeyMismatch when ``key`` names another camera than the message; FutureTime when its
        capture stamp lies beyond the allowed skew."""
        try:
            camera_id, _ = keys.parse_data_key(key)
        except ValueError as error:
            raise KeyMismatch(str(error)) from error
        if camera_id != message.camera_id:
            raise KeyMismatch(
                f"message of camera {message.camera_id!r} arrived on {key} (camera {camera_id!r})"
            )
        ahead_s = (message.capture_ns - self._now_ns()) / 1e9
        if ahead_s > self.settings.max_future_skew_s:
            raise FutureTime(
                f"frame {message.seq} of {camera_id} was captured {ahead_s:.3f} s in the future "
                f"(the allowed skew is {self.settings.max_future_skew_s:g} s)"
            )

    def _check_size(self, sample: InboundSample) -> None:
        attachment = 0 if sample.attachment is None else len(sample.attachment)
        check_size(self.settings.max_bytes, sample.key, len(sample.payload), attachment)


class CameraTable(Generic[T]):
    """Per-camera state: at most ``max_cameras`` entries, each forgotten once its camera has been
    silent for ``idle_timeout_s`` (``clock``: monotonic seconds). Not thread-safe: its owner
    serialises access (a service's one worker thread, or the gateway's lock)."""

    def __init__(
        self,
        max_cameras: int,
        idle_timeout_s: float,
        clock: Callable[[], float] = time.monotonic,
        on_evict: Callable[[str], None] | None = None,
    ) -> None:
        self.max_cameras = max_cameras
        self.idle_timeout_s = idle_timeout_s
        self._clock = clock
        self._on_evict = on_evict
        # Oldest use first, so idle cameras are found at the front.
        self._entries: OrderedDict[str, tuple[T, float]] = OrderedDict()
        self.evicted = 0

    @classmethod
    def from_settings(
        cls, settings: IngressSettings, on_evict: Callable[[str], None] | None = None
    ) -> CameraTable[T]:
        return cls(settings.max_cameras, settings.camera_idle_timeout_s, on_evict=on_evict)

    def get(self, camera_id: str) -> T | None:
        """The camera's entry, without counting this as a use."""
        entry = self._entries.get(camera_id)
        return None if entry is None else entry[0]

    def use(self, camera_id: str, factory: Callable[[], T]) -> T:
        """The camera's entry (made by ``factory`` for a new camera), marked used now.

        TooManyCameras when the camera is new and the table is full of cameras not yet idle:
        the cameras already served keep their state."""
        now = self._clock()
        self.evict_idle(now)
        if camera_id in self._entries:
            value = self._entries[camera_id][0]
        else:
            self._require_room(camera_id)
            value = factory()
        self._entries[camera_id] = (value, now)
        self._entries.move_to_end(camera_id)
        return value

    def put(self, camera_id: str, value: T) -> None:
        """Store the camera's newest entry (the rules of ``use``)."""
        self.use(camera_id, lambda: value)
        self._entries[camera_id] = (value, self._entries[camera_id][1])

    def restore(self, camera_id: str, value: T) -> None:
        """An entry loaded at start (a state file), used now; beyond the limit it is dropped."""
        if camera_id in self._entries or len(self._entries) < self.max_cameras:
            self._entries[camera_id] = (value, self._clock())
            self._entries.move_to_end(camera_id)

    def evict_idle(self, now: float | None = None) -> list[str]:
        """Forget every camera silent for longer than the timeout; their ids."""
        now = self._clock() if now is None else now
        gone = []
        while self._entries:
            camera_id, (_, used) = next(iter(self._entries.items()))
            if now - used <= self.idle_timeout_s:
                break
            del self._entries[camera_id]
            gone.append(camera_id)
            if self._on_evict is not None:
                self._on_evict(camera_id)
        self.evicted += len(gone)
        return gone

    def snapshot(self) -> dict[str, T]:
        """Every camera's entry, idle ones evicted first."""
        self.evict_idle()
        return {camera_id: value for camera_id, (value, _) in self._entries.items()}

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, camera_id: object) -> bool:
        return camera_id in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._entries))

    def _require_room(self, camera_id: str) -> None:
        if len(self._entries) >= self.max_cameras:
            raise TooManyCameras(
                f"camera {camera_id!r} refused: {len(self._entries)} cameras are active (the "
                f"limit; a camera is forgotten after {self.idle_timeout_s:g} s of silence)"
            )
