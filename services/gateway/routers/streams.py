"""WebSocket /v1/stream/tracks and /v1/stream/poses.

Query parameters: camera, class (a known class id or name), ids (tracks only, comma separated),
max_rate_hz, and the coordinate convention (frame, quaternion, units: see conventions.py). Each
message is ``{"type": "tracks"|"poses", "dropped": n, "dropped_total": n, "data": <the set>}``,
where ``dropped`` counts messages replaced by newer ones for this client since the previous one.
A bad parameter gets one ``{"type": "error", ...}`` message and close code 1008; a failure inside
the gateway (e.g. a message it cannot convert) one error message and close code 1011
(errors.FailuresAsJson, which also counts and logs it).
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.websockets import WebSocketDisconnected

from ..dependencies import gateway_context
from ..errors import BadParameter
from ..params import parse_camera, parse_class, parse_convention, parse_ids, parse_rate
from ..streams import StreamClient, StreamFilter, StreamKind

router = APIRouter(prefix="/v1/stream", tags=["streams"])
_POLICY_VIOLATION = 1008


@router.websocket("/tracks")
async def stream_tracks(websocket: WebSocket) -> None:
    await _serve(websocket, "tracks")


@router.websocket("/poses")
async def stream_poses(websocket: WebSocket) -> None:
    await _serve(websocket, "poses")


async def _serve(websocket: WebSocket, kind: StreamKind) -> None:
    await websocket.accept()
    try:
        client = _client_from_query(websocket, kind)
    except BadParameter as error:
        await websocket.send_json(
            {
                "type": "error",
                "error": "invalid_parameter",
                "message": f"{error.parameter}: {error.message}",
            }
        )
        await websocket.close(code=_POLICY_VIOLATION, reason=error.message[:120])
        return
    hub = gateway_context(websocket).hub
    hub.add(client)
    receiver = asyncio.create_task(_drain_incoming(websocket))
    try:
        while not receiver.done():
            sender = asyncio.create_task(client.next_envelope())
            done, _ = await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
            if sender not in done:
                sender.cancel()
                break
            await websocket.send_json(sender.result())
    except (WebSocketDisconnect, WebSocketDisconnected):
        pass  # the client left mid-send; any other failure goes on to FailuresAsJson
    finally:
        hub.remove(client)
        receiver.cancel()


def _client_from_query(websocket: WebSocket, kind: StreamKind) -> StreamClient:
    query = websocket.query_params
    allowed = {"camera", "class", "max_rate_hz", "frame", "quaternion", "units"} | (
        {"ids"} if kind == "tracks" else set()
    )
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
    return StreamClient(
        kind=kind, filter=stream_filter, min_interval_s=1.0 / rate_hz, convention=convention
    )


async def _drain_incoming(websocket: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a disconnect is noticed at once."""
    try:
        while True:
            await websocket.receive_text()
    except (WebSocketDisconnect, RuntimeError):
        return
