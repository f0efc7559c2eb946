"""gateway.ws_compression: the served WebSocket streams offer permessage-deflate only when asked
(zlib per client per message was the fan-out's largest cost), through the real server build."""

import threading
import time

import pytest
from support import free_port, loopback_zenoh
from websockets.sync.client import connect

from fleetsight.gateway.server import build_server
from fleetsight.settings import FleetSightSettings


@pytest.mark.parametrize("compression", [False, True])
def test_permessage_deflate_only_when_configured(compression):
    port = free_port()
    settings = FleetSightSettings.model_validate(
        {"gateway": {"port": port, "ws_compression": compression}}
    )
    with loopback_zenoh(1) as (session,):
        server = build_server(settings, session, "test")
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        try:
            deadline = time.monotonic() + 10
            while not server.started:
                assert time.monotonic() < deadline, "the gateway did not start"
                time.sleep(0.05)
            # The client offers permessage-deflate (websockets' default); the server decides.
            with connect(f"ws://127.0.0.1:{port}/v1/stream/tracks") as socket:
                assert socket.response is not None
                extensions = socket.response.headers.get("Sec-WebSocket-Extensions", "")
        finally:
            server.should_exit = True
            thread.join(timeout=10)
    assert ("permessage-deflate" in extensions) is compression, extensions
