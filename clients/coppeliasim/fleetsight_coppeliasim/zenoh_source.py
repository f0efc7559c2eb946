"""Tracks straight from the Zenoh bus (``fleetsight/<camera>/tracks``), without the gateway.

For a bridge on the same network as the FleetSight services: no HTTP hop, no token, but the
bridge then sees the bus's native convention only (world ENU, metres, xyzw, which frames.py
expects anyway). Each sample is the tracker's TrackSet as compact JSON; it is validated with the
SDK's TrackSet model, and a sample that is not one (bad JSON, a missing field, a set whose
camera_id is not the key's camera) is counted under ``undecodable`` and skipped: bad input never
stops the bridge.

The subscriber's callback runs on a Zenoh thread; it keeps only the newest set per camera
(latest-only, like the gateway's queues: a slow CoppeliaSim sees the newest poses, not a growing
backlog; a replaced set counts as ``replaced``) and wakes the event loop.
"""

from __future__ import annotations

import asyncio
import json
import logging
import threading
from collections import Counter
from types import TracebackType
from typing import Any

from fleetsight_client import TrackSet
from pydantic import ValidationError

from fleetsight_coppeliasim.settings import ZenohSource

log = logging.getLogger("fleetsight_coppeliasim")
PREFIX = "fleetsight"


def tracks_key(camera: str | None) -> str:
    """The key expression of one camera's tracks, or every camera's."""
    return f"{PREFIX}/{camera or '*'}/tracks"


def decode_track_set(key: str, payload: bytes) -> TrackSet:
    """One sample as a TrackSet; ValueError naming why it is not one."""
    parts = key.split("/")
    if len(parts) != 3 or parts[0] != PREFIX or parts[2] != "tracks":
        raise ValueError(f"{key!r} is not a tracks key ({PREFIX}/<camera>/tracks)")
    try:
        track_set = TrackSet.model_validate_json(payload)
    except ValidationError as error:
        first = error.errors(include_url=False, include_input=False)[0]
        where = ".".join(str(p) for p in first["loc"]) or "the message"
        raise ValueError(f"not a TrackSet: {where}: {first['msg']}") from None
    if track_set.camera_id != parts[1]:
        raise ValueError(f"a set of camera {track_set.camera_id!r} on {key!r}")
    return track_set


class ZenohTracks:
    """An async iterator of the newest TrackSet of each camera, from a Zenoh client session.

    Use with ``async with``: the session opens on enter and closes on exit."""

    def __init__(self, source: ZenohSource, counts: Counter[str]) -> None:
        self.source = source
        self.counts = counts
        self._lock = threading.Lock()
        self._pending: dict[str, TrackSet] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._arrived = asyncio.Event()
        self._session: Any = None
        self._subscriber: Any = None
        self._warned: set[str] = set()

    async def __aenter__(self) -> ZenohTracks:
        import zenoh  # the optional extra: fleetsight-coppeliasim[zenoh]

        self._loop = asyncio.get_running_loop()
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(self.source.mode))
        config.insert_json5("connect/endpoints", json.dumps(self.source.connect))
        config.insert_json5("scouting/multicast/enabled", json.dumps(False))
        self._session = await asyncio.to_thread(zenoh.open, config)
        key = tracks_key(self.source.camera)
        self._subscriber = self._session.declare_subscriber(key, self._on_sample)
        log.info("bridge: subscribed to %s on %s", key, self.source.connect)
        return self

    async def __aexit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
        if self._session is not None:
            self._session.close()
        self._subscriber = self._session = None

    def _on_sample(self, sample: Any) -> None:
        """Zenoh's thread: decode, keep the newest per camera, wake the loop."""
        key = str(sample.key_expr)
        try:
            track_set = decode_track_set(key, sample.payload.to_bytes())
        except ValueError as error:
            self.counts["undecodable"] += 1
            reason = str(error).split(":", 1)[0]
            if reason not in self._warned:  # once per kind of problem, then only counted
                self._warned.add(reason)
                log.warning("bridge: skipped a sample on %s: %s", key, error)
            return
        with self._lock:
            if track_set.camera_id in self._pending:
                self.counts["replaced"] += 1
            self._pending[track_set.camera_id] = track_set
        assert self._loop is not None
        self._loop.call_soon_threadsafe(self._arrived.set)

    def __aiter__(self) -> ZenohTracks:
        return self

    async def __anext__(self) -> TrackSet:
        while True:
            with self._lock:
                if self._pending:
                    camera = next(iter(self._pending))
                    return self._pending.pop(camera)
                self._arrived.clear()
            await self._arrived.wait()
