"""Gateway configuration."""

from __future__ import annotations

from typing import Self

from pydantic import Field, SecretStr, model_validator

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
    ws_compression: bool = Field(
        False,
        description="offer permessage-deflate on the WebSocket streams: about 5x fewer bytes of "
        "JSON, but zlib runs once per client per message (a deflate stream cannot be shared "
        "between clients), the largest cost of the fan-out with 100 clients; for clients on "
        "slow links",
    )
    ws_send_buffer_bytes: int = Field(
        131_072,
        ge=8192,
        le=64 * 1024 * 1024,
        description="bytes a WebSocket client may leave unread in the gateway's socket and "
        "transport buffers before its latest-only queue starts replacing messages (a fixed "
        "SO_SNDBUF: Linux would grow it to megabytes, so a stalled client kept taking every "
        "message for tens of seconds and a slow one read old ones); raise it for clients far "
        "away on fast links (it bounds what is in flight per round trip)",
    )
    registry_max_bytes: int = Field(
        65_536, ge=1024, description="largest robot type a PUT /v1/robots/{name} accepts"
    )
    read_tokens: list[SecretStr] = Field(
        default_factory=list,
        description="bearer tokens that may read every endpoint and stream (env: "
        "FLEETSIGHT_GATEWAY__READ_TOKENS='[\"...\"]'); with any token set, every endpoint but "
        "/v1/health needs one (the dashboard and API docs too: open /?token=<token> once in a "
        "browser, which sets a cookie)",
    )
    admin_tokens: list[SecretStr] = Field(
        default_factory=list,
        description="bearer tokens that may also change things (PUT /v1/robots/{name}); env: "
        "FLEETSIGHT_GATEWAY__ADMIN_TOKENS",
    )
    allowed_origins: list[str] = Field(
        default_factory=list,
        description="web origins (scheme://host:port) whose pages may open the WebSocket streams "
        "and call the API (CORS); the gateway's own origin (its dashboard) always may, a client "
        "sending no Origin (not a browser) is not concerned",
    )
    allow_anonymous: bool = Field(
        False,
        description="serve a non-loopback host without tokens (refused otherwise; logged loudly)",
    )
    ssl_certfile: str | None = Field(
        None, description="PEM certificate: serve HTTPS and WSS (tools/make_self_signed_cert.sh)"
    )
    ssl_keyfile: str | None = Field(None, description="PEM private key of ssl_certfile")

    @model_validator(mode="after")
    def _certificate_and_key_together(self) -> Self:
        if (self.ssl_certfile is None) != (self.ssl_keyfile is None):
            raise ValueError("ssl_certfile and ssl_keyfile go together: set both or neither")
        return self
