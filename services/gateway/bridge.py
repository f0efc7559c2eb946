"""Zenoh to gateway: subscribes to tracks, poses, status and liveliness; feeds LiveState and the
stream hub."""

from __future__ import annotations

import asyncio
import threading
import time
from typing import Protocol

import zenoh

from fleetsight.common.clock import ClockWatch
from fleetsight.common.errors import InvalidMessage
from fleetsight.common.ingress import Ingress
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import PoseSet, TrackSet

from .state import LiveState
from .streams import Message, StreamHub, StreamKind

SERVICE = "gateway"


class _Declared(Protocol):
    """A declared Zenoh entity, as the bridge uses it (zenoh's stubs leave undeclare untyped)."""

    def undeclare(self) -> None: ...


class ZenohBridge:
    """Runs on the gateway's ServiceRuntime; one worker thread decodes, the loop fans out."""

    def __init__(self, runtime: ServiceRuntime, state: LiveState, hub: StreamHub) -> None:
        self.runtime = runtime
        self.state = state
        self.hub = hub
        # The runtime's limits (gateway.server passes the config's ingress section to it).
        self.ingress = Ingress(runtime.ingress)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._worker: threading.Thread | None = None
        self._liveliness: _Declared | None = None
        # Every instance's clock offset from this host's, for /v1/health (common.clock).
        self.clocks = ClockWatch(runtime.session)

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._liveliness = self.runtime.session.liveliness().declare_subscriber(
            keys.ALL_ALIVE, self._on_liveliness, history=True
        )
        for selector in (keys.all_cameras("tracks"), keys.all_cameras("poses"), keys.ALL_STATUS):
            self.runtime.subscribe(selector)
        self.runtime.start()
        self._worker = threading.Thread(
            target=self.runtime.run_worker, args=(self.handle,), name="gateway-bridge", daemon=True
        )
        self._worker.start()
        self.clocks.start()

    def stop(self) -> None:
        self.clocks.stop()
        if self._liveliness is not None:
            self._liveliness.undeclare()
        self.runtime.close()
        if self._worker is not None:
            self._worker.join(timeout=5)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        if sample.key.startswith(f"{keys.PREFIX}/@status/"):
            self.state.put_status(self.ingress.status(sample))
            return
        try:
            _, topic = keys.parse_data_key(sample.key)
        except ValueError as error:
            raise InvalidMessage(str(error)) from error
        if topic == "tracks":
            tracks = self.ingress.message(sample, TrackSet)
            self.state.put_tracks(tracks)
            self._fan_out("tracks", tracks, sample.received_ns, start_ns)
        else:
            poses = self.ingress.message(sample, PoseSet)
            self.state.put_poses(poses)
            self._fan_out("poses", poses, sample.received_ns, start_ns)

    def _fan_out(self, kind: StreamKind, message: Message, received_ns: int, start_ns: int) -> None:
        self.runtime.record_output(message, start_ns)
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self.hub.publish, kind, message, received_ns)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        try:
            service, instance = keys.parse_service_key(str(sample.key_expr))
        except ValueError:
            return
        self.state.set_alive(service, instance, sample.kind == zenoh.SampleKind.PUT)
