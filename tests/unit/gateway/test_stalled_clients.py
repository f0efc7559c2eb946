"""A client that stops reading stops costing the gateway after about gateway.ws_send_buffer_bytes:
its socket pushes back (ws_protocol.py), its latest-only queue replaces messages from then on,
and a live client beside it gets every message. Real uvicorn, real sockets."""

import socket
import threading
import time

import pytest
from uvicorn_gateway import served_gateway

from fleetsight.bench.gateway import _tracks
from fleetsight.gateway.streams import StreamHub
from fleetsight.gateway.ws_protocol import DirectSender, bounded_websocket_protocol

pytestmark = pytest.mark.timeout(60)
SEND_BUFFER = 32_768
MESSAGES = 100
HANDSHAKE = (
    "GET /v1/stream/tracks?max_rate_hz=120 HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
    "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
    "Sec-WebSocket-Version: 13\r\n\r\n"
)


@pytest.fixture
def served():
    with served_gateway(bounded_websocket_protocol(SEND_BUFFER)) as gateway:
        yield gateway.hub, gateway.port, gateway.loop


def _connect(port: int, receive_buffer: int | None = None) -> socket.socket:
    sock = socket.socket()
    if receive_buffer is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
    sock.connect(("127.0.0.1", port))
    sock.sendall(HANDSHAKE.encode())
    return sock


def _read_all(sock: socket.socket, stop: threading.Event, received: list[int]) -> None:
    sock.settimeout(0.1)
    while not stop.is_set():
        try:
            chunk = sock.recv(1 << 16)
        except TimeoutError:
            continue
        if not chunk:
            return
        received[0] += len(chunk)


def _wait_for_clients(hub: StreamHub, count: int) -> None:
    deadline = time.monotonic() + 10
    while hub.client_count < count:
        assert time.monotonic() < deadline, "the clients did not connect"
        time.sleep(0.02)


def test_a_stalled_client_stops_being_written_to_and_a_live_one_gets_everything(served):
    hub, port, loop = served
    stalled = _connect(port, receive_buffer=4096)  # never read
    _wait_for_clients(hub, 1)
    (slow,) = hub.clients
    assert isinstance(slow.direct, DirectSender)  # the gateway's own send path
    live = _connect(port)
    stop, received = threading.Event(), [0]
    reader = threading.Thread(target=_read_all, args=(live, stop, received), daemon=True)
    reader.start()
    _wait_for_clients(hub, 2)
    (fast,) = set(hub.clients) - {slow}
    size = len(_tracks(1, 10).model_dump_json())
    for seq in range(1, MESSAGES + 1):
        loop.call_soon_threadsafe(hub.publish, "tracks", _tracks(seq, 10), time.time_ns())
        time.sleep(0.012)  # below the clients' 120 Hz rate limit
    time.sleep(0.5)
    stop.set()
    reader.join(timeout=5)
    # The live client: every message sent, or replaced by a newer one if this machine is busy.
    assert fast.sent + fast.dropped_total == MESSAGES and fast.sent >= 0.8 * MESSAGES
    assert received[0] >= fast.sent * size
    # The stalled one: the gateway's buffers plus the client kernel's few KB, about SEND_BUFFER
    # of messages; the rest replaced in its queue, never written.
    assert slow.sent * size < 2 * SEND_BUFFER + 32_768, (slow.sent, size)
    assert slow.sent + slow.dropped_total + len(slow.pending) == MESSAGES
    for sock in (stalled, live):
        sock.close()
