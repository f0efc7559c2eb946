"""GET /v1/cameras and /v1/cameras/{id}: what each camera is (its calibration) and what it last
delivered (fps, data age, stale when silent past stale_camera_s); /v1/cameras/{id}/preview.mjpg:
its frames with the pipeline's overlays (preview.py, preview_render.py)."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import StreamingResponse

from fleetsight.proto.messages import CAMERA_ID_PATTERN, ServiceStatus
from fleetsight.settings import FleetSightSettings

from ..cameras import calibration_json, camera_calibration
from ..dependencies import gateway_context, gateway_settings, live_state, system_settings
from ..docs_examples import CAMERA_EXAMPLE, ERRORS, example
from ..preview import PreviewFrames
from ..settings import GatewaySettings
from ..state import LiveState

router = APIRouter(prefix="/v1/cameras", tags=["cameras"], responses=ERRORS)


def _camera_status(state: LiveState) -> dict[str, ServiceStatus]:
    return {
        row.status.camera_id: row.status
        for row in state.health()
        if row.status is not None and row.service == "camera"
    }


def _delivery(state: LiveState, settings: GatewaySettings, camera_id: str) -> dict[str, Any]:
    """What the camera last delivered, as the gateway saw it."""
    tracks, poses = state.tracks(), state.poses()
    latest = tracks.get(camera_id) or poses.get(camera_id)
    fresh = state.freshness(settings.stale_camera_s).get(camera_id)
    status = _camera_status(state).get(camera_id)
    return {
        "last_seq": latest.seq if latest else None,
        "last_capture_ns": fresh.capture_ns if fresh else None,
        "age_ms": round(fresh.age_ms, 3) if fresh else None,
        "stale": fresh.stale if fresh else None,
        "fps": status.fps if status else None,
        "camera_state": status.state if status else None,
        "tracks": len(tracks[camera_id].tracks) if camera_id in tracks else 0,
    }


@router.get("", summary="Cameras seen or configured, with their latest data and camera status")
def cameras(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    system: Annotated[FleetSightSettings, Depends(system_settings)],
) -> dict[str, Any]:
    """``stale`` is true for a camera silent past stale_camera_s, null for one never heard."""
    seen = set(state.tracks()) | set(state.poses()) | set(_camera_status(state))
    configured = {c.id for c in system.cameras}
    rows = [
        {
            "camera_id": camera_id,
            "configured": camera_id in configured,
            **_delivery(state, settings, camera_id),
        }
        for camera_id in sorted(seen | configured)
    ]
    return {"cameras": rows}


@router.get(
    "/{camera_id}",
    summary="One camera: intrinsics, distortion, world pose, fps and data age",
    responses={200: example(CAMERA_EXAMPLE)},
)
def camera(
    state: Annotated[LiveState, Depends(live_state)],
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    system: Annotated[FleetSightSettings, Depends(system_settings)],
    camera_id: Annotated[str, Path(pattern=CAMERA_ID_PATTERN, description="camera id")],
) -> dict[str, Any]:
    """The calibration the pose service solves with (K in pixels, distortion in OpenCV order
    k1 k2 p1 p2 k3, the camera's pose in the world: ENU metres, quaternion xyzw, camera axes
    OpenCV's) and what the camera last delivered."""
    if camera_id not in {c.id for c in system.cameras}:
        known = ", ".join(c.id for c in system.cameras)
        raise HTTPException(
            status_code=404, detail=f"camera {camera_id!r} is not configured; cameras: {known}"
        )
    calibration, origin = camera_calibration(system, camera_id)
    source = next(c for c in system.cameras if c.id == camera_id).source.type
    return {
        "camera_id": camera_id,
        "source": source,
        **(calibration_json(calibration) if calibration is not None else {"calibration": None}),
        "calibration_source": origin,
        **_delivery(state, settings, camera_id),
    }


BOUNDARY = "fleetsight-frame"
CameraId = Annotated[str, Path(pattern=CAMERA_ID_PATTERN, description="camera id")]


@router.get(
    "/{camera_id}/preview.mjpg",
    summary="The camera's frames with the pipeline's overlays, as an MJPEG stream",
    response_class=StreamingResponse,
    responses={200: {"content": {f"multipart/x-mixed-replace; boundary={BOUNDARY}": {}}}},
)
async def preview(
    request: Request,
    system: Annotated[FleetSightSettings, Depends(system_settings)],
    camera_id: CameraId,
    fps: Annotated[float, Query(gt=0, le=30, description="most frames per second sent")] = 10.0,
    frames: Annotated[
        int | None, Query(ge=1, le=100_000, description="stop after this many frames")
    ] = None,
    truth: Annotated[
        bool, Query(description="also draw the simulator's ground truth (sim cameras)")
    ] = False,
) -> StreamingResponse:
    """Boxes and keypoints of the detections, pose axes (x red, y green, z blue), track ids.
    The gateway subscribes to the camera's frames only while someone watches, and encodes a JPEG
    only for a new frame (at most ``fps`` a second). An ``<img src=...>`` cannot send headers: with
    tokens set, pass ``?token=``."""
    if camera_id not in {c.id for c in system.cameras}:
        raise HTTPException(status_code=404, detail=f"camera {camera_id!r} is not configured")
    calibration, _ = camera_calibration(system, camera_id)
    context = gateway_context(request)
    return StreamingResponse(
        _mjpeg(context.preview, context.live, camera_id, calibration, fps, frames, truth),
        media_type=f"multipart/x-mixed-replace; boundary={BOUNDARY}",
        headers={"Cache-Control": "no-store"},
    )


async def _mjpeg(
    source: PreviewFrames,
    state: LiveState,
    camera_id: str,
    calibration: Any,
    fps: float,
    limit: int | None,
    truth: bool,
) -> AsyncIterator[bytes]:
    from ..preview_render import render  # Pillow, only once someone watches

    sent, last_seq = 0, -1
    with source.watching(camera_id):
        while limit is None or sent < limit:
            frame, detections = source.latest(camera_id)
            if frame is None or frame.header.seq == last_seq:
                await asyncio.sleep(min(0.05, 1.0 / fps))
                continue
            last_seq = frame.header.seq
            jpeg = await asyncio.to_thread(
                render,
                frame.header,
                frame.payload,
                calibration,
                detections=detections,
                poses=state.poses().get(camera_id),
                tracks=state.tracks().get(camera_id),
                truth=source.truth(camera_id) if truth else None,
            )
            part = (
                f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
            )
            yield part.encode() + jpeg + b"\r\n"
            sent += 1
            await asyncio.sleep(1.0 / fps)
