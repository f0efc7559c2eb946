"""GET /v1/health: what runs against what should."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends

from ..dependencies import gateway_settings, health_sources, live_state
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
) -> dict[str, Any]:
    return assess(state.health(), sources, settings.alive_timeout_s)
