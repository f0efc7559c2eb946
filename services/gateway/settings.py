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
    history_s: float = Field(
        300.0,
        ge=0,
        le=3600,
        description="seconds of tracks kept in memory for /v1/tracks/{id}/history and "
        "/v1/poses/at (0: none)",
    )
    history_max_samples: int = Field(
        200_000,
        ge=0,
        le=10_000_000,
        description="upper bound of track samples held (one per track per set; ~300 B each), "
        "whatever history_s says",
    )
    stale_camera_s: float = Field(
        2.0,
        gt=0,
        description="a camera whose last tracks or poses are older than this is stale: flagged, "
        "not served as live (REST and WebSocket)",
    )
    max_stream_clients: int = Field(
        256,
        ge=1,
        le=100_000,
        description="WebSocket clients at once (both streams together); one more is closed with "
        "code 1013 (try again later)",
    )
    registry_max_bytes: int = Field(
        65_536, ge=1024, description="largest robot type a PUT /v1/robots/{name} accepts"
    )
