"""The gateway's app under a real uvicorn server on a thread, for the tests that need real sockets
(the TestClient has no transport: no push-back, no direct send)."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import uvicorn
from fastapi import FastAPI
from support import free_port

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.settings import FleetSightSettings


@dataclass
class Served:
    app: FastAPI
    hub: StreamHub
    port: int
    loop: asyncio.AbstractEventLoop

    def publish(self, message: Any) -> None:
        """StreamHub.publish on the server's loop, as the bridge calls it."""
        self.loop.call_soon_threadsafe(self.hub.publish, "tracks", message, time.time_ns())

    def wait_for_clients(self, count: int, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.hub.client_count != count:
            assert time.monotonic() < deadline, f"{self.hub.client_count} clients, not {count}"
            time.sleep(0.02)


@contextmanager
def served_gateway(ws: Any, **config: Any) -> Iterator[Served]:
    """``ws``: uvicorn's ws option (the gateway's protocol class, or a name such as
    "websockets-sansio" for uvicorn's own); ``config``: more uvicorn.Config options."""
    hub = StreamHub()
    app = create_app(FleetSightSettings(), state=LiveState(), hub=hub)
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", ws=ws, **config)
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 10
    while not server.started:
        assert time.monotonic() < deadline, "the gateway did not start"
        time.sleep(0.02)
    try:
        yield Served(app, hub, port, server.servers[0].get_loop())
    finally:
        server.should_exit = True
        thread.join(timeout=10)
