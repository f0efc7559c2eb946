"""Gateway configuration."""

from __future__ import annotations

from pydantic import Field

from fleetsight.common.settings import StrictModel


class GatewaySettings(StrictModel):
    host: str = Field("127.0.0.1", description="interface to serve on; 0.0.0.0 for every one")
    port: int = Field(8000, ge=1, le=65535)
    max_stream_rate_hz: float = Field(
        120.0, gt=0, description="upper bound of a WebSocket client's max_rate_hz"
    )
    alive_timeout_s: float = Field(
        5.0, gt=0, description="a status older than this marks its instance stale in /v1/health"
    )
