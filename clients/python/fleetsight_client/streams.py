"""WebSocket streams as async iterators that reconnect with exponential backoff.

``async for message in client.stream_tracks(camera="cam0"): ...`` yields TracksMessage objects
(the gateway's envelope: ``type``, ``dropped``, ``dropped_total``, ``data``; ``age_ms`` where the
gateway states it). When the connection drops (the gateway restarts, the network blips) the
iterator reconnects by itself, waiting ``initial_backoff_s`` x ``multiplier``^n (capped at
``max_backoff_s``, with up to ``jitter`` of random extra so many clients do not reconnect in step)
after the n-th consecutive failure; a received message resets n. The gateway's queues are
latest-only, so nothing is replayed: a reconnected stream continues with the newest data.

Only data messages are yielded. Notices a gateway may send between them (``{"type": "stale",
"camera_id": ...}`` for a camera silent past its bound, ``{"type": "live", ...}`` when it speaks
again, and any type newer than this SDK) update ``stale_cameras`` and ``notices`` instead.

Retrying cannot fix everything: a close with code 1008 (a bad parameter, a refused token), 1003,
1007 or 4400-4499 (except 4429), or a handshake answered 401, 403 or 404, raises StreamRefused
with the gateway's reason. ``max_retries`` consecutive failures raise GatewayUnreachable (None:
retry for ever).
"""

from __future__ import annotations

import asyncio
import json
import random
from dataclasses import dataclass
from types import TracebackType
from typing import Generic, TypeVar
from urllib.parse import urlencode

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus

from fleetsight_client.errors import GatewayUnreachable, StreamRefused
from fleetsight_client.models import (
    PartialPosesMessage,
    PartialTracksMessage,
    PosesMessage,
    StreamMessage,
    TracksMessage,
)

Message = TypeVar("Message", bound=StreamMessage)
_FATAL_CLOSE_CODES = frozenset({1003, 1007, 1008})
_FATAL_HANDSHAKE_STATUS = frozenset({401, 403, 404})


@dataclass(frozen=True)
class StreamOptions:
    initial_backoff_s: float = 0.25
    max_backoff_s: float = 10.0
    multiplier: float = 2.0
    jitter: float = 0.1
    """Up to this fraction of the delay is added at random."""
    max_retries: int | None = None
    """Consecutive failures before GatewayUnreachable; None: never give up."""
    open_timeout_s: float = 5.0
    ping_interval_s: float | None = 10.0
    """Keep-alive pings: a peer gone without a close is noticed within about twice this."""
    seed: int | None = None
    """Seed of the jitter (tests); None: a random one."""

    def delay_s(self, failures: int, rng: random.Random) -> float:
        """The wait before the next attempt after ``failures`` consecutive failures (>= 1)."""
        base = min(self.max_backoff_s, self.initial_backoff_s * self.multiplier ** (failures - 1))
        return base * (1.0 + self.jitter * rng.random())


def is_fatal_close(code: int) -> bool:
    return code in _FATAL_CLOSE_CODES or (4400 <= code <= 4499 and code != 4429)


def websocket_url(base_url: str, kind: str, params: dict[str, str]) -> str:
    """http(s)://host:port -> ws(s)://host:port/v1/stream/<kind>?<params>."""
    scheme, _, rest = base_url.partition("://")
    ws_scheme = {"http": "ws", "https": "wss"}.get(scheme, scheme)
    query = f"?{urlencode(params)}" if params else ""
    return f"{ws_scheme}://{rest.rstrip('/')}/v1/stream/{kind}{query}"


class Stream(Generic[Message]):
    """One stream; iterate it with ``async for``; ``aclose()`` (or ``async with``) ends it."""

    model: type[Message]

    def __init__(
        self,
        base_url: str,
        kind: str,
        params: dict[str, str],
        token: str | None,
        options: StreamOptions,
    ) -> None:
        self.url = websocket_url(base_url, kind, params)
        self.options = options
        self.reconnects = 0
        """Connections opened after the first one."""
        self.failures = 0
        """Consecutive failures since the last message received."""
        self.last_error: str | None = None
        self._headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._rng = random.Random(options.seed)
        self._socket: ClientConnection | None = None
        self._connected_once = False
        self._closed = False
        self._refusal: str | None = None
        self._kind = kind
        self.stale_cameras: set[str] = set()
        """Cameras the gateway said were silent (a ``{"type": "stale"}`` notice) and that have
        not spoken since (``{"type": "live"}`` or a message of theirs)."""
        self.notices = 0
        """Messages that were not data (stale and live notices, and types newer than this SDK),
        which the iterator does not yield."""

    def __aiter__(self) -> Stream[Message]:
        return self

    async def __anext__(self) -> Message:
        while not self._closed:
            socket = self._socket or await self._connect()
            try:
                raw = await socket.recv()
            except ConnectionClosed as closed:
                self._socket = None
                self._on_closed(closed)
                continue
            message = json.loads(raw)
            kind = message.get("type") if isinstance(message, dict) else None
            if kind == "error":
                # The gateway explains, then closes: keep the reason for the close.
                self._refusal = f"{message.get('error')}: {message.get('message')}"
                continue
            self.failures = 0
            if kind != self._kind:
                self._notice(message)
                continue
            parsed = self.model.model_validate(message)
            self.stale_cameras.discard(str(message.get("data", {}).get("camera_id")))
            return parsed
        raise StopAsyncIteration

    def _notice(self, message: object) -> None:
        self.notices += 1
        if isinstance(message, dict) and isinstance(message.get("camera_id"), str):
            if message.get("type") == "stale":
                self.stale_cameras.add(message["camera_id"])
            elif message.get("type") == "live":
                self.stale_cameras.discard(message["camera_id"])

    def _on_closed(self, closed: ConnectionClosed) -> None:
        if self._closed:
            return
        code = closed.rcvd.code if closed.rcvd is not None else 1006
        reason = self._refusal or (closed.rcvd.reason if closed.rcvd is not None else "")
        self._refusal = None
        if is_fatal_close(code):
            raise StreamRefused(code, reason or "closed by the gateway")
        self.last_error = f"closed with code {code} {reason}".rstrip()
        self.failures += 1

    async def _connect(self) -> ClientConnection:
        while True:
            if self.failures:
                if (
                    self.options.max_retries is not None
                    and self.failures > self.options.max_retries
                ):
                    raise GatewayUnreachable(
                        f"{self.url}: {self.failures} consecutive failures, last: {self.last_error}"
                    )
                await asyncio.sleep(self.options.delay_s(self.failures, self._rng))
            try:
                socket = await connect(
                    self.url,
                    additional_headers=self._headers,
                    open_timeout=self.options.open_timeout_s,
                    ping_interval=self.options.ping_interval_s,
                )
            except InvalidStatus as refused:
                status = refused.response.status_code
                if status in _FATAL_HANDSHAKE_STATUS:
                    body = (
                        refused.response.body.decode(errors="replace")
                        if refused.response.body
                        else ""
                    )
                    raise StreamRefused(status, body or f"handshake answered {status}") from None
                self._failed(f"handshake answered {status}")
                continue
            except (OSError, TimeoutError, InvalidHandshake) as error:
                self._failed(f"{type(error).__name__}: {error}")
                continue
            if self._connected_once:
                self.reconnects += 1
            self._connected_once = True
            self._socket = socket
            return socket

    def _failed(self, why: str) -> None:
        self.last_error = why
        self.failures += 1

    async def aclose(self) -> None:
        self._closed = True
        if self._socket is not None:
            await self._socket.close()
            self._socket = None

    async def __aenter__(self) -> Stream[Message]:
        return self

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        await self.aclose()


class TrackStream(Stream[TracksMessage]):
    model = TracksMessage


class PoseStream(Stream[PosesMessage]):
    model = PosesMessage


class PartialTrackStream(Stream[PartialTracksMessage]):
    """A tracks stream opened with ``fields=``: tracks carry only the asked fields."""

    model = PartialTracksMessage


class PartialPoseStream(Stream[PartialPosesMessage]):
    model = PartialPosesMessage
