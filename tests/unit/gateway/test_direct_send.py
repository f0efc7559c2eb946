"""The streams' direct send (ws_protocol.DirectSender, streams.StreamClient.offer): the same bytes
as the ASGI send, written from the hub's own pass, latest-only for a stalled client, and a client
that leaves or fails never stops the others. Real uvicorn, real sockets; the TestClient falls back
to the ASGI send."""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import threading
import time

import pytest
from fastapi.testclient import TestClient
from pipeline_messages import pipeline_messages
from uvicorn_gateway import Served, served_gateway
from websockets.exceptions import ConnectionClosed
from websockets.frames import Frame, Opcode
from websockets.sync.client import connect

from fleetsight.bench.gateway import _tracks
from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.gateway.ws_protocol import (
    DirectSender,
    bounded_websocket_protocol,
    text_frame_header,
)
from fleetsight.settings import FleetSightSettings

pytestmark = pytest.mark.timeout(60)
PATH = "/v1/stream/tracks?max_rate_hz=120"
_VARYING = re.compile(rb'"(age_ms|silent_s)": ?[0-9.e+-]+')


@pytest.mark.parametrize("length", [0, 1, 125, 126, 65535, 65536, 200_000])
def test_the_frame_header_is_the_one_websockets_builds(length):
    payload = b"x" * length
    built = Frame(Opcode.TEXT, payload).serialize(mask=False)
    assert text_frame_header(length) + payload == built


def _raw_connect(port: int, receive_buffer: int | None = None) -> tuple[socket.socket, bytes]:
    """A WebSocket opened by hand; the bytes read past the handshake's answer."""
    sock = socket.socket()
    if receive_buffer is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
    sock.connect(("127.0.0.1", port))
    sock.sendall(
        f"GET {PATH} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
        "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
        "Sec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    answer = b""
    while b"\r\n\r\n" not in answer:
        answer += sock.recv(4096)
    head, _, rest = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock, rest


def _read_frames(sock: socket.socket, buffered: bytes, count: int) -> list[bytes]:
    """``count`` whole frames, each as it came on the wire (header and payload)."""
    frames, data = [], buffered
    sock.settimeout(10)
    while len(frames) < count:
        while True:
            size = _frame_size(data)
            if size is None or len(data) < size:
                break
            frames.append(data[:size])
            data = data[size:]
        if len(frames) < count:
            chunk = sock.recv(1 << 16)
            assert chunk, f"the socket closed after {len(frames)} frames"
            data += chunk
    return frames


def _frame_size(data: bytes) -> int | None:
    if len(data) < 2:
        return None
    length = data[1] & 0x7F
    if length == 126:
        return None if len(data) < 4 else 4 + struct.unpack("!H", data[2:4])[0]
    if length == 127:
        return None if len(data) < 10 else 10 + struct.unpack("!Q", data[2:10])[0]
    return 2 + length


def _payload(frame: bytes) -> bytes:
    length = frame[1] & 0x7F
    return frame[2 + {126: 2, 127: 8}.get(length, 0) :]


def _on_loop(served: Served, work):
    """``work()``'s result, run on the server's event loop in one pass."""

    async def run():
        return work()

    return asyncio.run_coroutine_threadsafe(run(), served.loop).result(timeout=10)


def _frames_for(ws, messages) -> tuple[list[bytes], list[tuple[bool, int, int]]]:
    """The frames one raw client gets for ``messages`` (then a stale and a live notice), and for
    each message, right after the hub's publish on the loop: (direct or not, sent, pending)."""
    with served_gateway(ws) as served:
        sock, rest = _raw_connect(served.port)
        served.wait_for_clients(1)
        (client,) = served.hub.clients

        def publish(message):
            served.hub.publish("tracks", message, time.time_ns())
            return client.direct is not None, client.sent, len(client.pending)

        after = []
        for message in messages:
            after.append(_on_loop(served, lambda m=message: publish(m)))
            time.sleep(0.02)  # past the client's 120 Hz rate limit
        _on_loop(served, lambda: served.hub.check_stale(0.0))
        time.sleep(0.02)
        served.publish(messages[0])
        frames = _read_frames(sock, rest, len(messages) + 3)
        sock.close()
    return frames, after


def test_the_direct_send_writes_the_bytes_of_the_asgi_send_from_the_hubs_own_pass():
    big = _tracks(2, 400)  # a payload past 65535 bytes: the 8-byte length
    messages = [_tracks(1, 10), big, _tracks(3, 0)]
    assert len(big.model_dump_json()) > 65535
    direct, direct_after = _frames_for(bounded_websocket_protocol(1 << 20), messages)
    asgi, asgi_after = _frames_for("websockets-sansio", messages)
    # Through the direct send, each message is out by the end of the hub's publish; behind the
    # ASGI send it waits for the client's task.
    assert direct_after == [(True, i, 0) for i in (1, 2, 3)]
    assert asgi_after == [(False, i, 1) for i in (0, 1, 2)]
    for ours, theirs in zip(direct, asgi, strict=True):
        # Each frame is what websockets builds for its payload, and the payloads are the same
        # but for the send time in age_ms (and silent_s).
        assert ours == Frame(Opcode.TEXT, _payload(ours)).serialize(mask=False)
        assert _VARYING.sub(b"", _payload(ours)) == _VARYING.sub(b"", _payload(theirs))
    kinds = [json.loads(_payload(f))["type"] for f in direct]
    assert kinds == ["tracks", "tracks", "tracks", "stale", "live", "tracks"]


def test_a_stalled_client_gets_the_newest_message_and_its_drop_count_when_it_reads_again():
    published = 80
    with served_gateway(bounded_websocket_protocol(32_768)) as served:
        sock, rest = _raw_connect(served.port, receive_buffer=4096)  # does not read for now
        served.wait_for_clients(1)
        (client,) = served.hub.clients
        assert isinstance(client.direct, DirectSender)
        for seq in range(1, published + 1):
            served.publish(_tracks(seq, 10))
            time.sleep(0.012)
        time.sleep(0.2)
        # Its task waits for the socket, holding only the newest message.
        assert client.busy and [p.message.seq for p in client.pending.values()] == [published]
        # Everything written before the socket filled, then the newest message once it drains.
        written = client.sent
        frames = [json.loads(_payload(f)) for f in _read_frames(sock, rest, written + 1)]
        sock.close()
    last = frames[-1]
    seqs = [f["data"]["seq"] for f in frames]
    assert seqs == sorted(set(seqs))  # in order, none twice
    assert last["data"]["seq"] == published and last["dropped"] > 0
    assert len(frames) + last["dropped_total"] == published
    assert sum(f["dropped"] for f in frames) == last["dropped_total"]


def _reader(port: int, received: list[int], stop: threading.Event) -> None:
    with connect(f"ws://127.0.0.1:{port}{PATH}", max_size=None) as ws:
        while not stop.is_set():
            try:
                received.append(json.loads(ws.recv(timeout=0.1))["data"]["seq"])
            except TimeoutError:
                continue


def test_clients_that_vanish_mid_stream_do_not_stop_the_others():
    with served_gateway(bounded_websocket_protocol(131_072)) as served:
        stop = threading.Event()
        received: list[list[int]] = [[] for _ in range(5)]
        readers = [
            threading.Thread(target=_reader, args=(served.port, r, stop), daemon=True)
            for r in received
        ]
        for reader in readers:
            reader.start()
        leavers = [_raw_connect(served.port)[0] for _ in range(10)]
        served.wait_for_clients(15)
        for seq in range(1, 61):
            served.publish(_tracks(seq, 10))
            if seq in (20, 40):  # a reset mid-stream, half of them each time
                for sock in leavers[:5] if seq == 20 else leavers[5:]:
                    sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                    sock.close()
            time.sleep(0.012)
        served.wait_for_clients(5)
        time.sleep(0.3)
        stop.set()
        for reader in readers:
            reader.join(timeout=5)
        errors = served.app.state.gateway.counters.errors
    assert errors == 0  # leaving is not a failure
    for seqs in received:
        # Every message, or (a busy machine) a newer one in its place: never a gap at the end.
        assert seqs == sorted(set(seqs)) and seqs[-1] == 60 and len(seqs) >= 48, seqs


def odd_covariance_tracks():
    tracks = pipeline_messages().world_tracks
    odd = tracks.tracks[0].model_copy(update={"covariance": [[0.0] * 5 for _ in range(5)]})
    return tracks.model_copy(update={"tracks": [odd, *tracks.tracks[1:]]})


def test_a_send_failing_in_the_hubs_pass_closes_that_client_with_1011_and_serves_the_others():
    with served_gateway(bounded_websocket_protocol(131_072)) as served:
        url = f"ws://127.0.0.1:{served.port}/v1/stream/tracks"
        with connect(url + "?frame=ned") as failing, connect(url) as native:
            served.wait_for_clients(2)
            served.publish(odd_covariance_tracks())
            error = json.loads(failing.recv(timeout=10))
            with pytest.raises(ConnectionClosed) as closed:
                failing.recv(timeout=10)
            message = json.loads(native.recv(timeout=10))
            served.wait_for_clients(1)
            served.publish(_tracks(7, 3))
            assert json.loads(native.recv(timeout=10))["data"]["seq"] == 7
        assert served.app.state.gateway.counters.errors == 1
    assert error["error"] == "unconvertible_message" and "5x5" in error["message"]
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1011
    assert message["type"] == "tracks" and len(message["data"]["tracks"]) == 3


def test_with_permessage_deflate_the_direct_send_compresses_through_websockets():
    with served_gateway(bounded_websocket_protocol(131_072), ws_per_message_deflate=True) as served:
        with connect(f"ws://127.0.0.1:{served.port}{PATH}") as ws:
            assert ws.response is not None
            assert "permessage-deflate" in ws.response.headers["Sec-WebSocket-Extensions"]
            served.wait_for_clients(1)
            assert served.hub.clients[0].direct is not None
            for seq in (1, 2):
                served.publish(_tracks(seq, 10))
                message = json.loads(ws.recv(timeout=10))
                assert message["data"]["seq"] == seq and len(message["data"]["tracks"]) == 10


def test_under_the_testclient_the_stream_falls_back_to_the_asgi_send():
    hub = StreamHub()
    app = create_app(FleetSightSettings(), state=LiveState(), hub=hub)
    with TestClient(app) as http, http.websocket_connect(PATH) as ws:
        deadline = time.monotonic() + 10
        while hub.client_count < 1:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert hub.clients[0].direct is None
        http.portal.call(hub.publish, "tracks", _tracks(5, 2))
        message = ws.receive_json()
    assert list(message) == ["type", "dropped", "dropped_total", "age_ms", "stale", "data"]
    assert message["data"]["seq"] == 5 and message["dropped"] == 0
