"""The doctor's look at the gateway over HTTP: ``GET /v1/health`` at gateway.host:port.

/v1/health stays open when the gateway has tokens, but a token in ``FLEETSIGHT_GATEWAY_TOKEN``
is sent where set (a proxy in front of the gateway may want one). A gateway bound to every
interface (0.0.0.0, ::) is asked on loopback; one with ssl_certfile over https, trusting that
certificate (the self-signed example's case).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from fleetsight.settings import FleetSightSettings

TOKEN_ENV = "FLEETSIGHT_GATEWAY_TOKEN"
_ANY_INTERFACE = {"0.0.0.0": "127.0.0.1", "::": "::1", "": "127.0.0.1"}


@dataclass(frozen=True)
class GatewayCheck:
    url: str
    reachable: bool
    status: str | None = None
    """The gateway's verdict: ok, degraded or down (None: no answer)."""
    reasons: list[str] = field(default_factory=list)
    error: str | None = None


def gateway_url(settings: FleetSightSettings) -> str:
    gateway = settings.gateway
    host = _ANY_INTERFACE.get(gateway.host, gateway.host)
    if ":" in host:
        host = f"[{host}]"
    scheme = "https" if gateway.ssl_certfile else "http"
    return f"{scheme}://{host}:{gateway.port}"


def check_gateway(settings: FleetSightSettings, timeout_s: float = 2.0) -> GatewayCheck:
    """Ask the gateway for its health; never raises (an unreachable gateway is a result)."""
    import httpx

    url = gateway_url(settings)
    token = os.environ.get(TOKEN_ENV)
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    verify: Any = settings.gateway.ssl_certfile or True
    try:
        response = httpx.get(f"{url}/v1/health", headers=headers, timeout=timeout_s, verify=verify)
    except httpx.HTTPError as error:
        return GatewayCheck(url, False, error=f"{type(error).__name__}: {error or 'no answer'}")
    try:
        body = response.json()
    except ValueError:
        body = None
    if not isinstance(body, dict) or not isinstance(body.get("status"), str):
        why = f"answered {response.status_code} without a health document: {response.text[:200]}"
        return GatewayCheck(url, True, error=why)
    reasons = [str(r) for r in body.get("reasons", []) if isinstance(r, str)]
    return GatewayCheck(url, True, body["status"], reasons)
