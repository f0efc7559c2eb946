"""The one error hierarchy of FleetSight.

Third-party errors (pydantic, zenoh, OpenCV, yaml) are translated into these at the point where
they enter our code, chained with ``from`` so the original cause stays visible.
"""

from __future__ import annotations


class FleetSightError(Exception):
    """Base of every error FleetSight raises on purpose."""


class ConfigError(FleetSightError):
    """A configuration file or environment variable is missing, unreadable or invalid."""


class TransportError(FleetSightError):
    """The Zenoh session could not be opened or a declaration failed."""


class SourceError(FleetSightError):
    """A camera source cannot be opened or stopped delivering frames."""


class ModelError(FleetSightError):
    """A model file is missing, corrupt or does not match what the service expects."""


class MessageRejected(FleetSightError):
    """An input message was refused at the edge of a service.

    ``reason`` is a short machine-readable word; it is the key under which the rejection is
    counted in ServiceStatus.rejected_by_reason.
    """

    reason: str = "invalid_message"

    def __init__(self, detail: str, *, reason: str | None = None) -> None:
        super().__init__(detail)
        if reason is not None:
            self.reason = reason
        self.detail = detail

    def __str__(self) -> str:
        return f"{self.reason}: {self.detail}"


class NotJson(MessageRejected):
    reason = "not_json"


class WrongSchema(MessageRejected):
    reason = "wrong_schema"


class InvalidMessage(MessageRejected):
    reason = "invalid_message"


class NonFiniteValue(MessageRejected):
    reason = "non_finite"


class FrameDecodeError(MessageRejected):
    reason = "undecodable_frame"


class TooLarge(MessageRejected):
    """A sample bigger than its key's byte limit, refused before it is copied or decoded."""

    reason = "too_large"


class FrameTooLarge(MessageRejected):
    """A frame whose width or height (FrameHeader, or a JPEG's own header) exceeds the limit."""

    reason = "frame_too_large"


class KeyMismatch(MessageRejected):
    """The key a message arrived on names another camera (or service) than its payload."""

    reason = "key_mismatch"


class FutureTime(MessageRejected):
    """A capture stamp further ahead of the receiver's clock than the allowed skew."""

    reason = "future_time"


class TooManyCameras(MessageRejected):
    """A new camera while the service already keeps state for its maximum of active cameras."""

    reason = "too_many_cameras"
