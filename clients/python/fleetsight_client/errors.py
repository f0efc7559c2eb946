"""What the SDK raises: one base class, so a caller can catch everything of ours at once."""

from __future__ import annotations

from typing import Any


class FleetSightClientError(Exception):
    """Base of every error the SDK raises."""


class GatewayError(FleetSightClientError):
    """The gateway answered with an error status; ``error`` and ``message`` are from its JSON
    body (``{"error": ..., "message": ...}``) where it sent one."""

    def __init__(self, status_code: int, error: str, message: str, body: Any = None) -> None:
        super().__init__(f"gateway answered {status_code} {error}: {message}")
        self.status_code = status_code
        self.error = error
        self.message = message
        self.body = body


class AuthenticationError(GatewayError):
    """401 or 403: no token, a wrong one, or one without the scope the request needs."""


class StreamRefused(FleetSightClientError):
    """The gateway closed a stream for a reason retrying cannot fix (a bad parameter, a refused
    token: close code 1008 or a 4xxx code, or a 401/403 handshake); ``code`` is the close code or
    HTTP status, ``reason`` the gateway's explanation."""

    def __init__(self, code: int, reason: str) -> None:
        super().__init__(f"stream refused ({code}): {reason}")
        self.code = code
        self.reason = reason


class GatewayUnreachable(FleetSightClientError):
    """A stream gave up reconnecting (``max_retries`` reached)."""
