"""The doctor's report: probe the router, listen, judge; one JSON-ready dict."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from fleetsight.common.errors import TransportError
from fleetsight.settings import FleetSightSettings

from .checks import (
    Finding,
    Thresholds,
    as_json,
    calibration_findings,
    exposure_findings,
    gateway_findings,
    router_findings,
    service_findings,
    service_rows,
)
from .gateway import check_gateway
from .probe import check_endpoint, observe


def examine(
    settings: FleetSightSettings,
    thresholds: Thresholds,
    window_s: float,
    gateway: bool | None = None,
) -> dict[str, Any]:
    """``{"ok", "router": [...], "gateway", "window_s", "services": [...], "problems": [...]}``;
    "ok" is False as soon as there is one problem. ``gateway``: ask its /v1/health (True), not
    (False), or when the config runs it (None); ``"gateway"`` is None when not asked."""
    endpoints = settings.zenoh.connect
    checks = [check_endpoint(endpoint) for endpoint in endpoints]
    problems: list[Finding] = router_findings(checks)
    if not endpoints:
        problems.append(Finding("router", "zenoh.connect", "zenoh.connect lists no endpoint"))
    usable = [c.endpoint for c in checks if c.reachable is not False]
    rows: list[dict[str, Any]] = []
    if usable:
        try:
            observation = observe(usable, window_s)
        except TransportError as error:
            problems.append(Finding("router", ", ".join(usable), str(error)))
        else:
            rows = service_rows(observation)
            problems += service_findings(observation, settings, thresholds)
            if observation.undecodable:
                problems.append(
                    Finding(
                        "status",
                        "@status",
                        f"{observation.undecodable} status messages "
                        "could not be decoded (a service of another version?)",
                    )
                )
    problems += calibration_findings(settings, thresholds)
    problems += exposure_findings(settings)
    if gateway is None:
        gateway = "gateway" in settings.expected_services()
    gateway_check = check_gateway(settings) if gateway else None
    if gateway_check is not None:
        problems += gateway_findings(gateway_check)
    return {
        "ok": not problems,
        "router": [asdict(check) for check in checks],
        "gateway": asdict(gateway_check) if gateway_check is not None else None,
        "window_s": window_s,
        "services": rows,
        "problems": [as_json(p) for p in problems],
    }
