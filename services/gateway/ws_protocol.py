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
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol


def bounded_websocket_protocol(send_buffer_bytes: int) -> type[asyncio.Protocol]:
    """The protocol class to give uvicorn.Config(ws=...)."""

    class BoundedWebSocketProtocol(WebSocketsSansIOProtocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            super().connection_made(transport)
            bound_send_buffer(transport, send_buffer_bytes)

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
