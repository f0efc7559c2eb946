"""WebSocket fan-out: every client has its own latest-only queue and rate limit.

A slow client never slows the gateway or another client: while it is busy, a newer message for the
same camera replaces the pending one, and the next message it receives says how many it lost.
Every message states its ``age_ms`` (send time - capture time) and ``stale`` (older than the
stale_camera_s bound); a camera that falls silent for that long gets one ``{"type": "stale"}``
notice (``StreamHub.check_stale``), and one ``{"type": "live"}`` when it speaks again.

Two ways out to a socket. Where the server offers a ``DirectSend`` (the gateway's own uvicorn
protocol, ws_protocol.py), a client that is idle, within its rate limit and writable is written to
straight from ``StreamHub.publish``: one loop pass serves every such client of a message, with no
task wake-up and none of the ASGI layers per send. A client that is busy, rate-limited or pushing
back (its socket's buffer full) waits in its own send task (routers/streams.py), which takes the
newest message once the socket drains. Without a DirectSend (another server, the TestClient) every
message goes through the task and the ASGI send. Both ways send the same bytes.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from fleetsight.proto.messages import PoseSet, TrackSet

from .conventions import Convention
from .metrics import GatewayMetrics, StreamInstruments
from .params import class_matches, track_matches

StreamKind = Literal["tracks", "poses"]
Message = TrackSet | PoseSet


class DirectSend(Protocol):
    """A WebSocket the hub writes text frames to without the ASGI send (ws_protocol.DirectSender);
    the server puts one in ``scope["extensions"][DIRECT_SEND]``."""

    def can_send(self) -> bool:
        """Open and not pushing back: a send now goes out without waiting."""
        ...

    def send(self, parts: Sequence[bytes]) -> bool:
        """Write one text frame of ``b"".join(parts)`` (UTF-8); False when the socket is closed or
        closing (nothing written)."""
        ...

    def write(self, parts: Sequence[bytes]) -> None:
        """``send`` without its check, right after ``can_send`` said yes."""
        ...

    async def wait_writable(self) -> None:
        """Until the socket takes writes again (or is gone: ``send`` then says so)."""
        ...


DIRECT_SEND = "fleetsight.direct_send"
"""The ASGI scope extension under which the gateway's uvicorn protocol offers a DirectSend."""


@dataclass(frozen=True)
class StreamFilter:
    camera: str | None = None
    ids: frozenset[int] | None = None
    """Track ids to keep (tracks stream only: poses are not filtered by id)."""
    class_filter: int | str | None = None
    """A class id or name to keep (checked against the known classes before it gets here)."""

    def apply(self, message: Message) -> Message | None:
        """The message narrowed to the filter, or None if it is for another camera."""
        if self.camera is not None and message.camera_id != self.camera:
            return None
        if isinstance(message, TrackSet) and (
            self.ids is not None or self.class_filter is not None
        ):
            kept = [t for t in message.tracks if track_matches(t, self.class_filter, self.ids)]
            return message.model_copy(update={"tracks": kept})
        if isinstance(message, PoseSet) and self.class_filter is not None:
            poses = [
                p
                for p in message.poses
                if class_matches(p.class_id, p.class_name, self.class_filter)
            ]
            return message.model_copy(update={"poses": poses})
        return message


@dataclass(eq=False)
class Published:
    """A message as the hub hands it out, with its JSON text per (convention, fields) made once:
    a hundred clients asking for the same thing share one serialisation."""

    message: Message
    received_ns: int = 0
    """time.time_ns() when the gateway took the sample from Zenoh (the start of
    fleetsight_gateway_send_latency_seconds)."""
    _texts: dict[tuple[Convention, frozenset[str] | None], bytes] = field(default_factory=dict)

    def narrowed(self, wanted: StreamFilter) -> Published | None:
        """This message as a client with filter ``wanted`` gets it: itself, a narrowed copy
        (with serialisations of its own), or None (another camera)."""
        kept = wanted.apply(self.message)
        if kept is None or kept is self.message:
            return None if kept is None else self
        return Published(kept, self.received_ns)

    def data_json(self, convention: Convention, fields: frozenset[str] | None) -> bytes:
        """The JSON of the message's ``data`` for this convention and fields, UTF-8, made once."""
        key = (convention, fields)
        text = self._texts.get(key)
        if text is None:
            data = convention.apply(self.message.model_dump(mode="json", by_alias=True))
            if fields is not None:
                items = "tracks" if isinstance(self.message, TrackSet) else "poses"
                data[items] = [{k: v for k, v in i.items() if k in fields} for i in data[items]]
            text = self._texts[key] = json.dumps(data, separators=(",", ":")).encode()
        return text


@dataclass(eq=False)
class StreamClient:
    """One WebSocket's queue: at most one pending message per camera."""

    kind: StreamKind
    filter: StreamFilter
    min_interval_s: float
    convention: Convention = field(default_factory=Convention)
    fields: frozenset[str] | None = None
    """Keys of each track or pose to send (None: all of them)."""
    stale_after_s: float = 2.0
    metrics: GatewayMetrics | None = None
    direct: DirectSend | None = None
    """The socket, when the server offers a direct send (``offer`` then writes to it itself
    while the client is idle)."""
    pending: OrderedDict[str, Published] = field(default_factory=OrderedDict)
    notices: list[dict[str, Any]] = field(default_factory=list)
    """Stale and live notices, sent before any data (at most one per camera change)."""
    dropped_since_sent: int = 0
    dropped_total: int = 0
    sent: int = 0
    last_sent_monotonic: float = 0.0
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    closed: bool = False
    busy: bool = False
    """The send task has left its wait (a message to send, the rate limit or a full socket to
    wait out): ``offer`` leaves the client to it."""
    failure: Exception | None = None
    """What went wrong in a send from ``offer`` (e.g. a message the convention cannot convert):
    the send task raises it, as if the failure had been its own."""
    in_flight_received_ns: int | None = None
    """received_ns of the message whose frame next_frame returned last (None for a notice)."""

    def __post_init__(self) -> None:
        self._instruments: StreamInstruments | None = (
            None if self.metrics is None else self.metrics.stream(self.kind)
        )

    def close(self) -> None:
        """The socket is gone: next_frame returns None from now on."""
        self.closed = True
        self.wake.set()

    def offer(self, published: Published) -> None:
        """Queue ``published`` (already narrowed to this client's filter: StreamHub.publish),
        replacing the pending message of its camera; send it at once if the client is idle,
        within its rate limit and its socket writable (a DirectSend), else wake its task."""
        idle = not self.pending and not self.notices and not self.busy and not self.closed
        camera = published.message.camera_id
        pending = self.pending
        if camera in pending:
            self.dropped_since_sent += 1
            self.dropped_total += 1
            if self._instruments is not None:
                self._instruments.dropped.inc()
            pending.move_to_end(camera)
        pending[camera] = published
        direct = self.direct
        if idle and direct is not None:
            now = time.monotonic()
            if now >= self.last_sent_monotonic + self.min_interval_s and direct.can_send():
                self._send_now(direct, now)
                return
        self.wake.set()

    def _send_now(self, direct: DirectSend, now: float) -> None:
        """Write the pending message from the hub's pass (``direct.can_send()`` just said yes, and
        nothing ran since: the write goes out unchecked)."""
        try:
            direct.write(self._take_message(now))
            self.send_done()
        except Exception as error:  # one client's failure must not stop the fan-out
            self.failure = error
            self.close()

    async def next_frame(self) -> Sequence[bytes] | None:
        """Wait for a message, the client's rate limit and (with a DirectSend) a writable socket;
        the parts of the text frame to send (UTF-8), None once the client is closed."""
        self.busy = False
        while not self.pending and not self.notices and not self.closed:
            self.wake.clear()
            await self.wake.wait()
        if self.closed:
            return None
        self.busy = True
        self.in_flight_received_ns = None
        if self.notices:
            return [json.dumps(self.notices.pop(0)).encode()]
        wait_s = self.last_sent_monotonic + self.min_interval_s - time.monotonic()
        if wait_s > 0:
            await asyncio.sleep(wait_s)
        if self.direct is not None:
            # Before taking the message: the newest one goes out once the socket drains, and
            # those replaced while it was full count as dropped.
            await self.direct.wait_writable()
        if self.closed:
            return None
        if not self.pending:  # only a notice came in while waiting
            return [json.dumps(self.notices.pop(0)).encode()]
        return self._take_message(time.monotonic())

    def _take_message(self, now: float) -> list[bytes]:
        """The oldest pending message's frame parts; counts it as sent at ``now``
        (time.monotonic())."""
        _, published = self.pending.popitem(last=False)
        data = published.data_json(self.convention, self.fields)
        age_s = max(0, time.time_ns() - published.message.capture_ns) / 1e9
        # The envelope around the shared text: {"type", "dropped", "dropped_total", "age_ms",
        # "stale", "data"}.
        head = (
            f'{{"type":"{self.kind}","dropped":{self.dropped_since_sent},'
            f'"dropped_total":{self.dropped_total},"age_ms":{age_s * 1e3:.3f},'
            f'"stale":{"true" if age_s > self.stale_after_s else "false"},"data":'
        )
        self.dropped_since_sent = 0
        self.in_flight_received_ns = published.received_ns
        self.sent += 1
        self.last_sent_monotonic = now
        if self._instruments is not None:
            self._instruments.sent.inc()
            self._instruments.send_age.observe(age_s)
        return [head.encode(), data, b"}"]

    def send_done(self) -> None:
        """The frame next_frame returned has been written to the socket: observe the time from
        the sample's receipt to now (what the gateway adds: decoding, fan-out, this client's queue
        and rate limit, serialisation and the socket write)."""
        self.busy = False
        received_ns, self.in_flight_received_ns = self.in_flight_received_ns, None
        if received_ns is not None and self._instruments is not None:
            seconds = max(0, time.time_ns() - received_ns) / 1e9
            self._instruments.send_latency.observe(seconds)

    def notify(self, notice: dict[str, Any]) -> None:
        camera = notice.get("camera_id")
        if self.filter.camera is not None and camera != self.filter.camera:
            return
        self.notices.append(notice)
        self.wake.set()


class StreamHub:
    """Owned by the event loop; ``publish`` and ``check_stale`` must run on it (the bridge uses
    call_soon_threadsafe)."""

    def __init__(self, metrics: GatewayMetrics | None = None) -> None:
        self._clients: set[StreamClient] = set()
        self.metrics = metrics
        self._last_heard: dict[tuple[StreamKind, str], tuple[float, int]] = {}
        """(kind, camera) -> (monotonic receipt time, capture_ns) of its newest message."""
        self._stale: set[tuple[StreamKind, str]] = set()

    def add(self, client: StreamClient) -> None:
        self._clients.add(client)
        self._count_clients()

    def remove(self, client: StreamClient) -> None:
        self._clients.discard(client)
        self._count_clients()

    def _count_clients(self) -> None:
        if self.metrics is not None:
            for kind in ("tracks", "poses"):
                count = sum(1 for c in self._clients if c.kind == kind)
                self.metrics.ws_clients.labels(kind).set(count)

    def publish(self, kind: StreamKind, message: Message, received_ns: int | None = None) -> None:
        """Offer ``message`` to every client of ``kind``; ``received_ns`` is when the gateway took
        it from Zenoh (time.time_ns(); now when not given)."""
        key = (kind, message.camera_id)
        self._last_heard[key] = (time.monotonic(), message.capture_ns)
        if key in self._stale:
            self._stale.discard(key)
            self._notify(kind, {"type": "live", "camera_id": message.camera_id})
        published = Published(message, received_ns if received_ns is not None else time.time_ns())
        # One narrowed copy per distinct filter, so clients asking for the same thing share its
        # serialisations too (Published caches them per convention and fields).
        by_filter: dict[StreamFilter, Published | None] = {}
        for client in self._clients:
            if client.kind != kind:
                continue
            wanted = client.filter
            if wanted in by_filter:
                shared = by_filter[wanted]
            else:
                shared = by_filter[wanted] = published.narrowed(wanted)
            if shared is not None:
                client.offer(shared)

    def check_stale(self, stale_after_s: float) -> None:
        """Tell the clients of every camera silent for longer than ``stale_after_s`` (once)."""
        now, now_ns = time.monotonic(), time.time_ns()
        for key, (heard, capture_ns) in self._last_heard.items():
            if key in self._stale or now - heard <= stale_after_s:
                continue
            self._stale.add(key)
            kind, camera_id = key
            notice = {
                "type": "stale",
                "camera_id": camera_id,
                "silent_s": round(now - heard, 3),
                "age_ms": round((now_ns - capture_ns) / 1e6, 3),
            }
            self._notify(kind, notice)

    def _notify(self, kind: StreamKind, notice: dict[str, Any]) -> None:
        for client in self._clients:
            if client.kind == kind:
                client.notify(notice)

    @property
    def client_count(self) -> int:
        return len(self._clients)

    @property
    def clients(self) -> tuple[StreamClient, ...]:
        return tuple(self._clients)
