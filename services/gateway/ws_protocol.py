"""uvicorn's WebSocket protocol with a bound on what waits unread for one client.

The streams' latest-only queues (streams.py) drop an old message for a newer one only while a
client's socket pushes back. Left to itself, Linux grows a loopback or LAN socket's send buffer
to megabytes (autotuning follows the congestion window, and loopback's segments are 64 KB), so a
client that stops reading goes on taking every message for tens of seconds, each write costing
the event loop as much as a live client's, and a slow one reads messages seconds old out of the
kernel's buffers. A fixed SO_SNDBUF (which turns that autotuning off for the socket) and the
transport's write-buffer limits make the push-back come after ``send_buffer_bytes`` or so;
from then on the client's sender waits, takes only the newest message when the socket drains,
and costs nothing in between.

The protocol also offers the streams a direct send (a ``DirectSender`` in
``scope["extensions"]["fleetsight.direct_send"]``): the text frame is built here and written to
the transport, past Starlette's WebSocket, the middleware's send wrappers, uvicorn's ASGI send and
websockets' frame building, which were most of a send's CPU (README, "Performance").
"""

from __future__ import annotations

import asyncio
import socket
import struct
from collections.abc import Sequence
from typing import Any, cast

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol
from websockets.http11 import Request
from websockets.protocol import State

from .streams import DIRECT_SEND


def bounded_websocket_protocol(send_buffer_bytes: int) -> type[asyncio.Protocol]:
    """The protocol class to give uvicorn.Config(ws=...)."""

    class BoundedWebSocketProtocol(WebSocketsSansIOProtocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            super().connection_made(transport)
            bound_send_buffer(transport, send_buffer_bytes)

        def handle_connect(self, event: Request) -> None:
            super().handle_connect(event)
            # The ASGI task it created has not run yet: the scope can still take the extension.
            if self.response.status_code == 101:
                # uvicorn types each extension as a dict; the ASGI spec leaves the value open.
                extensions = cast(dict[str, Any] | None, self.scope["extensions"])
                if extensions is not None:
                    extensions[DIRECT_SEND] = DirectSender(self)

    return BoundedWebSocketProtocol


def bound_send_buffer(transport: Any, send_buffer_bytes: int) -> None:
    """Split ``send_buffer_bytes`` between the kernel's send buffer and the transport's (which
    pauses the writer above a quarter of it); the kernel counts its buffers' overhead against
    SO_SNDBUF (and doubles the value given for it): together they hold about
    ``send_buffer_bytes`` of messages."""
    sock = transport.get_extra_info("socket")
    if sock is not None and sock.family in (socket.AF_INET, socket.AF_INET6):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, send_buffer_bytes // 4)
    transport.set_write_buffer_limits(high=send_buffer_bytes // 4, low=send_buffer_bytes // 8)


class DirectSender:
    """Text frames straight to a WebSocketsSansIOProtocol's transport (streams.DirectSend).

    It keeps to what uvicorn's own send checks: nothing before the handshake's 101, after a close
    (ours or the peer's) or once the transport is closing or lost. Push-back stays the
    transport's: ``can_send`` is False and ``wait_writable`` waits while it is paused above its
    high-water mark, so a stalled client's latest-only queue takes over as it does behind the ASGI
    send. With permessage-deflate negotiated, the frame goes through the websockets connection
    (which compresses it)."""

    __slots__ = ("_conn", "_protocol", "_transport")

    def __init__(self, protocol: WebSocketsSansIOProtocol) -> None:
        self._protocol = protocol
        # Both are set before the handshake and never replaced: read once, not per send.
        self._conn = protocol.conn
        self._transport = protocol.transport

    def _open(self) -> bool:
        # The websockets connection leaves OPEN on any close, ours (the ASGI close, a keepalive
        # timeout, a parser error) or the peer's, and is OPEN only once the 101 is out; a lost
        # connection leaves it as it was, but its transport is closed then.
        return self._conn.state is State.OPEN and not self._transport.is_closing()

    def can_send(self) -> bool:
        return self._protocol.writable.is_set() and self._open()

    async def wait_writable(self) -> None:
        await self._protocol.writable.wait()  # connection_lost sets it too

    def send(self, parts: Sequence[bytes]) -> bool:
        if not self._open():
            return False
        self.write(parts)
        return True

    def write(self, parts: Sequence[bytes]) -> None:
        if self._conn.extensions:
            self._conn.send_text(b"".join(parts))
            self._transport.write(b"".join(self._conn.data_to_send()))
        else:
            self._transport.write(b"".join((text_frame_header(sum(map(len, parts))), *parts)))


_HEADER_16 = struct.Struct("!BBH")
_HEADER_64 = struct.Struct("!BBQ")


def text_frame_header(length: int) -> bytes:
    """RFC 6455 5.2 header of a final, unmasked (server to client) text frame of ``length``
    payload bytes, no extension bits."""
    if length < 126:
        return bytes((0x81, length))
    if length < 1 << 16:
        return _HEADER_16.pack(0x81, 126, length)
    return _HEADER_64.pack(0x81, 127, length)
