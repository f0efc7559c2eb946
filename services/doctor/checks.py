"""`fleetsight doctor`'s verdicts: from what was heard on Zenoh and the config, what is wrong.

Every finding names its check, what it is about, and why, in one line a person can act on:

* ``router``: an endpoint of ``zenoh.connect`` cannot be reached (probe.check_endpoint says why);
* ``missing``: a service the config runs (FleetSightSettings.expected_services) was not heard;
* ``silent``: alive on Zenoh but no status during the window (hung, or stopped with SIGSTOP);
* ``state``: the instance reports itself degraded (its detail says why) or starting;
* ``stalled``: a pipeline stage processed nothing during the window while frames flowed from the
  cameras (the stage before it may be the cause: the first stalled stage in order is the one);
* ``data_age``: its last output was older than ``max_age_ms`` when published;
* ``clock_skew``: its host's clock differs from this host's by more than ``max_skew_ms`` (status
  time against local receive time, the median over the window; transport delay included);
* ``exposure``: the config's router (or this client's own session) listens beyond loopback
  with no authentication (common.zenoh_session.exposure_warning says which endpoints);
* ``gateway``: the gateway's /v1/health (gateway.py) cannot be reached, answers no health
  document, or says ``degraded`` or ``down`` (with its reasons);
* ``calibration``: a camera's calibration (``created``, else the file's modification time for
  ``pose.calibration_dir``) is older than ``max_calibration_age_days``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fleetsight.settings import FleetSightSettings

from .gateway import GatewayCheck
from .probe import EndpointCheck, Heard, Observation

FRAME_STAGES = ("camera", "detector", "pose", "tracker")


@dataclass(frozen=True)
class Thresholds:
    max_age_ms: float = 1000.0
    max_skew_ms: float = 250.0
    max_calibration_age_days: float = 365.0


@dataclass(frozen=True)
class Finding:
    check: str
    subject: str
    message: str


def service_rows(observation: Observation) -> list[dict[str, Any]]:
    """One row per instance heard or alive: rates, counts over the window, data age, clock."""
    rows = []
    for service, instance in sorted(set(observation.heard) | observation.alive):
        heard = observation.heard.get((service, instance))
        row: dict[str, Any] = {
            "service": service,
            "instance": instance,
            "alive": (service, instance) in observation.alive,
            "heard": heard is not None,
        }
        if heard is not None:
            last = heard.last
            row.update(
                host=last.host,
                camera=last.camera_id,
                state=last.state,
                fps=round(last.fps, 2),
                processed_in_window=last.processed - heard.first.processed,
                processed=last.processed,
                dropped=last.dropped,
                rejected=last.rejected,
                errors=last.errors,
                data_age_ms=None if last.last_age_ms is None else round(last.last_age_ms, 1),
                status_age_s=round((time.time_ns() - heard.last_received_ns) / 1e9, 2),
                clock_offset_ms=round(heard.clock_offset_ms, 1),
                detail=last.detail,
            )
        rows.append(row)
    return rows


def router_findings(checks: list[EndpointCheck]) -> list[Finding]:
    return [
        Finding(
            "router", check.endpoint, f"cannot reach the router at {check.endpoint}: {check.error}"
        )
        for check in checks
        if check.reachable is False
    ]


def service_findings(
    observation: Observation, settings: FleetSightSettings, thresholds: Thresholds
) -> list[Finding]:
    findings: list[Finding] = []
    by_service: dict[str, list[Heard]] = {}
    for (service, _), heard in observation.heard.items():
        by_service.setdefault(service, []).append(heard)
    seen = {service for service, _ in observation.heard} | {s for s, _ in observation.alive}
    for service, why in settings.expected_services().items():
        if service not in seen:
            reason = f" (needed: {why})" if why else ""
            findings.append(Finding("missing", service, f"{service}: not on Zenoh{reason}"))
    for service, instance in sorted(observation.alive - set(observation.heard)):
        findings.append(
            Finding(
                "silent",
                f"{service} {instance}",
                f"{service} {instance}: alive, but no "
                f"status in {observation.window_s:g} s (hung or stopped?)",
            )
        )
    for (service, instance), heard in sorted(observation.heard.items()):
        findings += _instance_findings(f"{service} {instance}", heard, thresholds)
    findings += _stalled(by_service, observation.window_s)
    return findings


def _instance_findings(label: str, heard: Heard, thresholds: Thresholds) -> list[Finding]:
    findings = []
    last = heard.last
    if last.state in ("degraded", "starting"):
        findings.append(Finding("state", label, f"{label}: {last.state}: {last.detail or '-'}"))
    if last.last_age_ms is not None and last.last_age_ms > thresholds.max_age_ms:
        findings.append(
            Finding(
                "data_age",
                label,
                f"{label}: its last output was {last.last_age_ms:.0f} ms "
                f"old (capture to publish; limit {thresholds.max_age_ms:g} ms)",
            )
        )
    offset = heard.clock_offset_ms
    if abs(offset) > thresholds.max_skew_ms:
        direction = "behind" if offset > 0 else "ahead of"
        findings.append(
            Finding(
                "clock_skew",
                label,
                f"{label}: host {last.host}'s clock is about "
                f"{abs(offset):.0f} ms {direction} this host's (limit "
                f"{thresholds.max_skew_ms:g} ms): run NTP/chrony on both",
            )
        )
    return findings


def _stalled(by_service: dict[str, list[Heard]], window_s: float) -> list[Finding]:
    """Stages that processed nothing in the window while the cameras delivered frames."""
    cameras = by_service.get("camera", [])
    if not any(h.last.processed > h.first.processed for h in cameras):
        if cameras:
            return [Finding("stalled", "camera", f"camera: no frame in {window_s:g} s")]
        return []
    findings = []
    for stage in FRAME_STAGES[1:]:
        for heard in by_service.get(stage, []):
            if heard.last.processed == heard.first.processed and len(heard.offsets_ms) > 1:
                label = f"{stage} {heard.last.instance}"
                findings.append(
                    Finding(
                        "stalled",
                        label,
                        f"{label}: processed nothing in {window_s:g} s "
                        "while the cameras delivered frames",
                    )
                )
    return findings


def calibration_findings(settings: FleetSightSettings, thresholds: Thresholds) -> list[Finding]:
    limit_s = thresholds.max_calibration_age_days * 86400.0
    now = time.time()
    findings = []
    for camera in settings.cameras:
        made: float | None = None
        where = "the config"
        if settings.pose.calibration_dir is not None:
            path = Path(settings.pose.calibration_dir) / f"{camera.id}.json"
            where = str(path)
            made = _file_made(path)
        elif camera.calibration is not None and camera.calibration.created:
            made = _parse_time(camera.calibration.created)
        if made is not None and now - made > limit_s:
            days = (now - made) / 86400.0
            findings.append(
                Finding(
                    "calibration",
                    camera.id,
                    f"camera {camera.id}: calibration ({where}) "
                    f"is {days:.0f} days old (limit {thresholds.max_calibration_age_days:g}"
                    "): recalibrate (`fleetsight calibrate`)",
                )
            )
    return findings


def gateway_findings(check: GatewayCheck) -> list[Finding]:
    """A problem line when the gateway is unreachable or not ``ok``."""
    if not check.reachable:
        return [Finding("gateway", check.url, f"unreachable: {check.error}")]
    if check.status is None:
        return [Finding("gateway", check.url, str(check.error))]
    if check.status == "ok":
        return []
    why = "; ".join(check.reasons) or "no reason given"
    return [Finding("gateway", check.url, f"/v1/health says {check.status}: {why}")]


def exposure_findings(settings: FleetSightSettings) -> list[Finding]:
    """The router `fleetsight up` starts, and the services' own sessions, open to anyone."""
    from fleetsight.common.zenoh_session import exposure_warning

    sessions = {"zenoh": settings.zenoh}
    if settings.router.enabled:
        sessions["router"] = settings.router.zenoh_settings(settings.zenoh)
    findings = []
    for subject, zenoh_settings in sessions.items():
        warning = exposure_warning(zenoh_settings)
        if warning:
            findings.append(Finding("exposure", subject, warning))
    return findings


def _file_made(path: Path) -> float | None:
    import json

    try:
        created = json.loads(path.read_text(encoding="utf-8")).get("created")
        return _parse_time(created) if created else os.path.getmtime(path)
    except (OSError, ValueError, AttributeError):
        return None


def _parse_time(text: str) -> float | None:
    try:
        moment = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    stamp = moment.timestamp()
    return stamp if math.isfinite(stamp) else None


def as_json(finding: Finding) -> dict[str, str]:
    return asdict(finding)
