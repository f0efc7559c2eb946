"""WebSocket /v1/stream/tracks and /v1/stream/poses.

Query parameters: camera, class (a known class id or name), ids (tracks only, comma separated),
fields (keys of each track or pose to send, comma separated), max_rate_hz, and the coordinate
convention (frame, quaternion, units: see conventions.py). Each message is
``{"type": "tracks"|"poses", "dropped": n, "dropped_total": n, "age_ms": ms, "stale": bool,
"data": <the set>}``, where ``dropped`` counts messages replaced by newer ones for this client
since the previous one and ``age_ms`` is send time - capture time; a camera silent past
stale_camera_s gets ``{"type": "stale", "camera_id", "silent_s", "age_ms"}`` (and
``{"type": "live", "camera_id"}`` when it is back). A bad parameter gets one
``{"type": "error", ...}`` message and close code 1008; a client beyond max_stream_clients one
error message and close code 1013 (try again later); a failure inside the gateway (e.g. a message
it cannot convert) one error message and close code 1011 (errors.FailuresAsJson, which also counts
and logs it).
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.websockets import WebSocketDisconnected

from ..dependencies import gateway_context
from ..errors import BadParameter
from ..params import (
    parse_camera,
    parse_class,
    parse_convention,
    parse_fields,
    parse_ids,
    parse_rate,
)
from ..streams import DIRECT_SEND, DirectSend, StreamClient, StreamFilter, StreamKind

router = APIRouter(prefix="/v1/stream", tags=["streams"])
_POLICY_VIOLATION = 1008
_TRY_AGAIN_LATER = 1013


@router.websocket("/tracks")
async def stream_tracks(websocket: WebSocket) -> None:
    await _serve(websocket, "tracks")


@router.websocket("/poses")
async def stream_poses(websocket: WebSocket) -> None:
    await _serve(websocket, "poses")


async def _serve(websocket: WebSocket, kind: StreamKind) -> None:
    context = gateway_context(websocket)
    await websocket.accept()
    try:
        client = _client_from_query(websocket, kind)
    except BadParameter as error:
        context.metrics.ws_refused.labels("invalid_parameter").inc()
        await _refuse(
            websocket, "invalid_parameter", f"{error.parameter}: {error.message}", _POLICY_VIOLATION
        )
        return
    hub = context.hub
    limit = context.settings.max_stream_clients
    if hub.client_count >= limit:
        context.metrics.ws_refused.labels("too_many_clients").inc()
        await _refuse(
            websocket,
            "too_many_clients",
            f"the gateway serves at most {limit} WebSocket clients (gateway.max_stream_clients)",
            _TRY_AGAIN_LATER,
        )
        return
    hub.add(client)
    receiver = asyncio.create_task(_drain_incoming(websocket))
    # No task per message: the receiver's end (the client left) wakes the queue with nothing.
    receiver.add_done_callback(lambda _: client.close())
    # The send loop is a task of its own: this handler runs under a dozen ASGI layers (uvicorn,
    # the middleware, routing), each a coroutine frame that every resume passes through, and it
    # would resume once per message per client; the task's stack is the loop and the send.
    sender = asyncio.create_task(_send_loop(websocket, client))
    try:
        await sender
    except (WebSocketDisconnect, WebSocketDisconnected):
        pass  # the client left mid-send; any other failure goes on to FailuresAsJson
    finally:
        hub.remove(client)
        receiver.cancel()
        sender.cancel()


async def _send_loop(websocket: WebSocket, client: StreamClient) -> None:
    """What the hub leaves to the task (streams.py): the client was busy, rate-limited or its
    socket full; every message where the server offers no direct send."""
    direct = client.direct
    while (parts := await client.next_frame()) is not None:
        if direct is None:
            await websocket.send_text(b"".join(parts).decode())
        elif not direct.send(parts):
            return  # the socket is closing: the client left
        client.send_done()
    if client.failure is not None:
        raise client.failure  # a send from the hub's fan-out failed: FailuresAsJson reports it


async def _refuse(websocket: WebSocket, error: str, message: str, code: int) -> None:
    await websocket.send_json({"type": "error", "error": error, "message": message})
    await websocket.close(code=code, reason=message[:120])


def _client_from_query(websocket: WebSocket, kind: StreamKind) -> StreamClient:
    query = websocket.query_params
    allowed = {
        "camera",
        "class",
        "fields",
        "max_rate_hz",
        "frame",
        "quaternion",
        "units",
        "token",
    } | ({"ids"} if kind == "tracks" else set())
    unknown = sorted(set(query) - allowed)
    if unknown:
        raise BadParameter(unknown[0], f"unknown parameter; allowed: {', '.join(sorted(allowed))}")
    context = gateway_context(websocket)
    rate_hz = parse_rate(query.get("max_rate_hz"), context.settings.max_stream_rate_hz)
    stream_filter = StreamFilter(
        camera=parse_camera(query.get("camera")),
        ids=parse_ids(query.get("ids"), "ids"),
        class_filter=context.classes.check(
            parse_class(query.get("class")), context.live.classes_seen()
        ),
    )
    convention = parse_convention(query.get("frame"), query.get("quaternion"), query.get("units"))
    direct: DirectSend | None = (websocket.scope.get("extensions") or {}).get(DIRECT_SEND)
    return StreamClient(
        kind=kind,
        filter=stream_filter,
        min_interval_s=1.0 / rate_hz,
        convention=convention,
        fields=parse_fields(query.get("fields"), kind),
        stale_after_s=context.settings.stale_camera_s,
        metrics=context.metrics,
        direct=direct,
    )


async def _drain_incoming(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a disconnect is noticed at once."""
    try:
        while True:
            await websocket.receive_text()
    except (WebSocketDisconnect, RuntimeError):
        return
