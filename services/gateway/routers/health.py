"""GET /v1/health and /v1/cameras: what runs against what should, and what each camera last
delivered."""

from __future__ import annotations

import dataclasses
import time
from typing import Annotated, Any

from fastapi import APIRouter, Depends

from fleetsight.common.clock import ClockWatch

from ..dependencies import clock_watch, gateway_settings, health_sources, live_state
from ..health import HealthSources, assess
from ..settings import GatewaySettings
from ..state import LiveState

router = APIRouter(prefix="/v1", tags=["health"])


@router.get(
    "/health",
    summary="Every service the config expects and every instance seen: ok, degraded or down, "
    "with the reasons",
)
def health(
    settings: Annotated[GatewaySettings, Depends(gateway_settings)],
    state: Annotated[LiveState, Depends(live_state)],
    sources: Annotated[HealthSources, Depends(health_sources)],
    clocks: Annotated[ClockWatch | None, Depends(clock_watch)],
) -> dict[str, Any]:
    body = assess(state.health(), sources, settings.alive_timeout_s)
    body["clocks"] = _clocks(clocks)
    return body


def _clocks(watch: ClockWatch | None) -> dict[str, Any] | None:
    """Each instance's clock offset from the gateway host's (`fleetsight clocks` measures the
    same from anywhere); None before the first measurement or without Zenoh."""
    latest = watch.latest if watch else None
    if latest is None:
        return None
    measured_ns, offsets = latest
    return {
        "measured_ns": measured_ns,
        "max_abs_offset_ms": max((abs(o.offset_ms) for o in offsets), default=None),
        "offsets": [dataclasses.asdict(o) for o in offsets],
    }


@router.get("/cameras", summary="Cameras seen, with their latest frame and camera status")
def cameras(state: Annotated[LiveState, Depends(live_state)]) -> dict[str, Any]:
    now_ns = time.time_ns()
    camera_status = {
        row.status.camera_id: row.status
        for row in state.health()
        if row.status is not None and row.service == "camera"
    }
    tracks, poses = state.tracks(), state.poses()
    rows = []
    for camera_id in sorted(set(tracks) | set(poses) | set(camera_status)):
        latest = tracks.get(camera_id) or poses.get(camera_id)
        status = camera_status.get(camera_id)
        rows.append(
            {
                "camera_id": camera_id,
                "last_seq": latest.seq if latest else None,
                "last_capture_ns": latest.capture_ns if latest else None,
                "age_ms": (now_ns - latest.capture_ns) / 1e6 if latest else None,
                "fps": status.fps if status else None,
                "camera_state": status.state if status else None,
                "tracks": len(tracks[camera_id].tracks) if camera_id in tracks else 0,
            }
        )
    return {"cameras": rows}
