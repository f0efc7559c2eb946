"""WebSocket fan-out: every client has its own latest-only queue and rate limit.

A slow client never slows the gateway or another client: while it is busy, a newer message for the
same camera replaces the pending one, and the next message it receives says how many it lost.
"""

from __future__ import annotations

import asyncio
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Literal

from fleetsight.proto.messages import PoseSet, TrackSet

from .conventions import Convention
from .params import class_matches, track_matches

StreamKind = Literal["tracks", "poses"]
Message = TrackSet | PoseSet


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
class StreamClient:
    """One WebSocket's queue: at most one pending message per camera."""

    kind: StreamKind
    filter: StreamFilter
    min_interval_s: float
    convention: Convention = field(default_factory=Convention)
    pending: OrderedDict[str, Message] = field(default_factory=OrderedDict)
    dropped_since_sent: int = 0
    dropped_total: int = 0
    sent: int = 0
    last_sent_monotonic: float = 0.0
    wake: asyncio.Event = field(default_factory=asyncio.Event)

    def offer(self, message: Message) -> None:
        narrowed = self.filter.apply(message)
        if narrowed is None:
            return
        if narrowed.camera_id in self.pending:
            self.dropped_since_sent += 1
            self.dropped_total += 1
        self.pending[narrowed.camera_id] = narrowed
        self.pending.move_to_end(narrowed.camera_id)
        self.wake.set()

    async def next_envelope(self) -> dict[str, Any]:
        """Wait for a message and the client's rate limit; the JSON-ready envelope to send."""
        while not self.pending:
            self.wake.clear()
            await self.wake.wait()
        wait_s = self.last_sent_monotonic + self.min_interval_s - time.monotonic()
        if wait_s > 0:
            await asyncio.sleep(wait_s)
        _, message = self.pending.popitem(last=False)
        envelope = {
            "type": self.kind,
            "dropped": self.dropped_since_sent,
            "dropped_total": self.dropped_total,
            "data": self.convention.apply(message.model_dump(mode="json", by_alias=True)),
        }
        self.dropped_since_sent = 0
        self.sent += 1
        self.last_sent_monotonic = time.monotonic()
        return envelope


class StreamHub:
    """Owned by the event loop; ``publish`` must run on it (the bridge uses
    call_soon_threadsafe)."""

    def __init__(self) -> None:
        self._clients: set[StreamClient] = set()

    def add(self, client: StreamClient) -> None:
        self._clients.add(client)

    def remove(self, client: StreamClient) -> None:
        self._clients.discard(client)

    def publish(self, kind: StreamKind, message: Message) -> None:
        for client in self._clients:
            if client.kind == kind:
                client.offer(message)

    @property
    def client_count(self) -> int:
        return len(self._clients)
