"""GET /v1/health: what runs against what should."""

from __future__ import annotations

import dataclasses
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
