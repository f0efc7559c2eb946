"""The SDK's stream machinery against a real local WebSocket server (websockets) scripted per
connection: the bearer token it sends, what it retries and what it refuses, its backoff, and the
REST client's token header and 401 mapping (httpx's MockTransport answers there: today's gateway
has no auth to refuse with)."""

import asyncio
import json
import random
import time

import httpx
import pytest
from fleetsight_client import (
    AuthenticationError,
    FleetSightClient,
    GatewayUnreachable,
    StreamOptions,
    StreamRefused,
)
from fleetsight_client.rest import AsyncFleetSightClient
from fleetsight_client.streams import is_fatal_close, websocket_url
from support import free_port
from websockets.asyncio.server import serve

pytestmark = pytest.mark.timeout(30)
FAST = StreamOptions(initial_backoff_s=0.05, max_backoff_s=0.2, jitter=0.0)


def envelope(seq: int) -> str:
    data = {
        "schema": "fleetsight.trackset.v1",
        "camera_id": "cam0",
        "seq": seq,
        "capture_ns": time.time_ns(),
        "tracker": "t",
        "frame_id": "world",
        "tracks": [],
    }
    return json.dumps({"type": "tracks", "dropped": 0, "dropped_total": 0, "data": data})


async def run_against(script, options=FAST, token=None, take=3, **stream_args):
    """Serve ``script(connection_index, websocket)`` per connection; collect ``take`` messages.
    Returns (messages, stream, the requests the server saw)."""
    seen = []
    count = [0]

    async def handler(websocket):
        seen.append((time.monotonic(), websocket.request))
        count[0] += 1
        await script(count[0], websocket)

    port = free_port()
    async with serve(handler, "127.0.0.1", port):
        client = AsyncFleetSightClient(f"http://127.0.0.1:{port}", token=token)
        stream = client.stream_tracks(options=options, **stream_args)
        messages = []
        try:
            async for message in stream:
                messages.append(message)
                if len(messages) == take:
                    break
        finally:
            await stream.aclose()
            await client.aclose()
    return messages, stream, seen


def test_token_and_filters_go_on_the_handshake():
    async def script(_n, websocket):
        for seq in range(3):
            await websocket.send(envelope(seq))
        await asyncio.sleep(1)

    messages, _, seen = asyncio.run(
        run_against(script, token="s3cret", camera="cam0", ids=[3, 4], max_rate_hz=7.5)
    )
    request = seen[0][1]
    assert request.headers["Authorization"] == "Bearer s3cret"
    assert request.path == "/v1/stream/tracks?camera=cam0&ids=3%2C4&max_rate_hz=7.5"
    assert [m.data.seq for m in messages] == [0, 1, 2]


def test_drops_are_retried_with_growing_backoff_and_reset_by_a_message():
    """Connections 1-3 close at once (1011, 1013, abnormal); the 4th serves. The waits before
    attempts 2, 3, 4 are at least 0.05, 0.1, 0.2 s; after a message the failures count is 0."""

    async def script(n, websocket):
        if n == 1:
            await websocket.close(1011, "internal")
        elif n == 2:
            await websocket.close(1013, "full, try later")
        elif n == 3:
            websocket.transport.abort()
        else:
            for seq in range(3):
                await websocket.send(envelope(seq))
            await asyncio.sleep(1)

    messages, stream, seen = asyncio.run(run_against(script))
    assert len(seen) == 4 and stream.reconnects == 3 and stream.failures == 0
    gaps = [b[0] - a[0] for a, b in zip(seen, seen[1:], strict=False)]
    # The waits are lower bounds (the backoff held); the upper bound is loose for a busy machine.
    for gap, wait in zip(gaps, (0.05, 0.1, 0.2), strict=True):
        assert wait <= gap < wait + 1.5, gaps


@pytest.mark.parametrize("code", [1008, 4401, 4403])
def test_policy_closes_are_refused_with_the_reason(code):
    async def script(_n, websocket):
        await websocket.send(
            json.dumps(
                {"type": "error", "error": "unauthorized", "message": "a bearer token is required"}
            )
        )
        await websocket.close(code, "no token")

    with pytest.raises(StreamRefused) as refused:
        asyncio.run(run_against(script))
    assert refused.value.code == code
    assert refused.value.reason == "unauthorized: a bearer token is required"


def test_a_401_handshake_is_refused_not_retried():
    async def handler(connection, request):
        return connection.respond(401, "bearer token required\n")

    async def scenario():
        port = free_port()
        async with serve(lambda ws: None, "127.0.0.1", port, process_request=handler):
            client = AsyncFleetSightClient(f"http://127.0.0.1:{port}")
            async for _ in client.stream_poses(options=FAST):
                pass

    with pytest.raises(StreamRefused) as refused:
        asyncio.run(scenario())
    assert refused.value.code == 401 and "bearer token required" in refused.value.reason


def test_gives_up_after_max_retries_on_a_dead_port():
    async def scenario():
        client = AsyncFleetSightClient(f"http://127.0.0.1:{free_port()}")
        started = time.monotonic()
        with pytest.raises(GatewayUnreachable, match="4 consecutive failures"):
            async for _ in client.stream_tracks(
                options=StreamOptions(initial_backoff_s=0.01, max_retries=3, jitter=0.0)
            ):
                pass
        return time.monotonic() - started

    assert asyncio.run(scenario()) < 5


def test_backoff_is_capped_and_jittered_within_bounds():
    options = StreamOptions(initial_backoff_s=0.5, max_backoff_s=4.0, multiplier=2.0, jitter=0.2)
    rng = random.Random(0)
    delays = [options.delay_s(n, rng) for n in range(1, 9)]
    bases = [0.5, 1, 2, 4, 4, 4, 4, 4]
    assert all(b <= d <= 1.2 * b for d, b in zip(delays, bases, strict=True))
    assert is_fatal_close(1008) and is_fatal_close(4403) and not is_fatal_close(4429)
    assert not is_fatal_close(1011) and not is_fatal_close(1013) and not is_fatal_close(1006)
    assert websocket_url("https://gw:8443/", "poses", {}) == "wss://gw:8443/v1/stream/poses"


def test_rest_sends_the_token_and_maps_401_to_authentication_error():
    seen = []

    def respond(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        if request.url.path == "/v1/tracks":
            return httpx.Response(401, json={"error": "unauthorized", "message": "bad token"})
        return httpx.Response(200, json={"status": "ok", "reasons": [], "services": []})

    with FleetSightClient("http://gw", token="t0k", transport=httpx.MockTransport(respond)) as c:
        assert c.health().status == "ok"
        with pytest.raises(AuthenticationError) as refused:
            c.tracks(class_="rover")
    assert all(r.headers["Authorization"] == "Bearer t0k" for r in seen)
    assert refused.value.status_code == 401 and refused.value.message == "bad token"
    assert seen[1].url.params["class"] == "rover"


def test_notices_between_messages_are_not_yielded_but_kept():
    """A newer gateway's stale/live notices and a type this SDK does not know."""

    async def script(_n, websocket):
        await websocket.send(json.dumps({"type": "stale", "camera_id": "cam0", "silent_s": 3}))
        await websocket.send(json.dumps({"type": "stale", "camera_id": "cam1", "silent_s": 3}))
        await websocket.send(json.dumps({"type": "something_new", "x": 1}))
        await websocket.send(envelope(0))
        await websocket.send(json.dumps({"type": "live", "camera_id": "cam1"}))
        await websocket.send(envelope(1))
        await asyncio.sleep(1)

    messages, stream, _ = asyncio.run(run_against(script, take=2))
    assert [m.data.seq for m in messages] == [0, 1]
    assert stream.notices == 4 and stream.stale_cameras == set()
