"""/v1/health's judgement: what the config says should run, against what runs.

Three sources, each knowing what the others cannot:

* the system config: which services should run (`FleetSightSettings.expected_services`: those
  `supervisor.services` lists, and the stages they read from), one camera per `cameras` entry;
* Zenoh: which instances are alive (liveliness) and what each last reported (ServiceStatus);
* under `fleetsight up`, the supervisor's report (fleetsight.common.supervision): children still
  loading, waiting for a restart or given up, with the error line each printed last.

Every expected service gets a state and, unless it runs, a one-line reason. The overall status is
`down` when one is given up (it will not come back by itself), `degraded` when anything else is
not running (missing, starting, restarting, stale, degraded, gone), `ok` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from fleetsight.common.supervision import ChildReport, SupervisorReport, read_report
from fleetsight.settings import FleetSightSettings

from .state import InstanceHealth

OverallStatus = Literal["ok", "degraded", "down"]


@dataclass(frozen=True)
class ExpectedService:
    service: str
    instance: str | None
    """A camera's id; None: any instance of the service will do."""
    why: str | None = None
    """None: the config lists it; otherwise why it is needed (a stage a listed one reads from)."""

    @property
    def label(self) -> str:
        """Its name in reasons, as `fleetsight up` names its child (camera-cam0, detector,
        detector-det-a)."""
        return self.service if self.instance is None else f"{self.service}-{self.instance}"


@dataclass(frozen=True)
class HealthSources:
    """What /v1/health compares: set once by create_app."""

    expected: tuple[ExpectedService, ...] = ()
    supervisor_report: Path | None = None
    """The file `fleetsight up` keeps its children's states in; None when not supervised."""

    @classmethod
    def from_settings(
        cls, settings: FleetSightSettings, supervisor_report: Path | None = None
    ) -> HealthSources:
        expected: list[ExpectedService] = []
        for service, why in settings.expected_services().items():
            if service == "camera":
                expected += [ExpectedService("camera", c.id, why) for c in settings.cameras]
            elif service == "detector" and settings.supervisor.detectors is not None:
                expected += [
                    ExpectedService("detector", d.instance, why)
                    for d in settings.supervisor.detectors
                ]
            else:
                expected.append(ExpectedService(service, None, why))
        return cls(tuple(expected), supervisor_report)


@dataclass(frozen=True)
class _Verdict:
    state: str
    detail: str | None = None
    """Why it is not running (None when it runs)."""

    def reason(self, label: str) -> str | None:
        return None if self.state == "running" else f"{label}: {self.detail}"


def assess(
    rows: list[InstanceHealth], sources: HealthSources, alive_timeout_s: float
) -> dict[str, Any]:
    """The /v1/health document: `status`, `reasons`, `supervised`, and one entry in `services`
    per instance seen (its liveliness and last status, as before) or expected and not seen."""
    report = read_report(sources.supervisor_report) if sources.supervisor_report else None
    expected = list(sources.expected) + _supervised_only(sources.expected, report)
    entries: list[dict[str, Any]] = []
    counted: list[tuple[str, _Verdict]] = []
    claimed: set[tuple[str, str]] = set()
    for wanted in expected:
        child = _child_for(wanted, report)
        matches = [row for row in rows if _matches(wanted, row)]
        claimed |= {(row.service, row.instance) for row in matches}
        verdict = _judge(wanted, matches, child, alive_timeout_s)
        counted.append((wanted.label, verdict))
        primary = _primary(matches, alive_timeout_s)
        if primary is None:
            entries.append(_absent_entry(wanted, child, verdict.reason(wanted.label), verdict))
        for row in matches:
            if row is primary:
                reason = verdict.reason(wanted.label)
                entries.append(_entry(row, verdict, reason, alive_timeout_s, True, child))
                continue
            own = _seen_verdict(row, alive_timeout_s)
            label = f"{row.service} {row.instance}"
            entries.append(_entry(row, own, own.reason(label), alive_timeout_s, True, None))
            if own.state != "running" and row.alive:
                # A second live instance that is unwell counts; a dead one the living replaced
                # does not (hand-run services get a new instance name when restarted).
                counted.append((label, own))
    for row in rows:
        if (row.service, row.instance) not in claimed:
            own = _seen_verdict(row, alive_timeout_s)
            label = f"{row.service} {row.instance}"
            entries.append(_entry(row, own, own.reason(label), alive_timeout_s, False, None))
            counted.append((label, own))
    reasons = [reason for label, v in counted if (reason := v.reason(label)) is not None]
    status: OverallStatus = "ok"
    if any(v.state == "given_up" for _, v in counted):
        status = "down"
    elif reasons or not entries:
        status = "degraded"
    return {
        "status": status,
        "reasons": reasons,
        "supervised": report is not None,
        "services": entries,
    }


def _supervised_only(
    expected: tuple[ExpectedService, ...], report: SupervisorReport | None
) -> list[ExpectedService]:
    """Children the supervisor runs that the config's pipeline does not name (the router)."""
    if report is None:
        return []
    return [
        ExpectedService(child.service, child.instance if child.service == "camera" else None)
        for child in report.children
        if not any(_same(wanted, child) for wanted in expected)
    ]


def _same(wanted: ExpectedService, child: ChildReport) -> bool:
    if wanted.service != child.service:
        return False
    return wanted.instance is None or wanted.instance == child.instance


def _child_for(wanted: ExpectedService, report: SupervisorReport | None) -> ChildReport | None:
    if report is None:
        return None
    return next((child for child in report.children if _same(wanted, child)), None)


def _matches(wanted: ExpectedService, row: InstanceHealth) -> bool:
    if row.service != wanted.service:
        return False
    if wanted.instance is None:
        return True
    # A camera instance is named after its camera unless `run --instance` named it otherwise;
    # its status still says which camera it serves.
    scope = row.status.camera_id if row.status is not None else None
    return wanted.instance in (row.instance, scope)


def _seen_verdict(row: InstanceHealth, alive_timeout_s: float) -> _Verdict:
    """What an instance's liveliness and last status say of it."""
    status, age = row.status, row.status_age_s
    if not row.alive:
        if status is None or age is None:
            return _Verdict("gone", "not alive on Zenoh")
        return _Verdict("gone", f"not alive on Zenoh (last status {age:.0f} s ago: {status.state})")
    if status is None or age is None:
        return _Verdict("starting", "alive, no status yet")
    if age > alive_timeout_s:
        return _Verdict("stale", f"alive, but no status for {age:.1f} s")
    if status.state == "running":
        return _Verdict("running")
    return _Verdict(status.state, status.detail or status.state)


def _judge(
    wanted: ExpectedService,
    matches: list[InstanceHealth],
    child: ChildReport | None,
    alive_timeout_s: float,
) -> _Verdict:
    seen = [_seen_verdict(row, alive_timeout_s) for row in matches]
    if any(verdict.state == "running" for verdict in seen):
        return _Verdict("running")
    if child is not None and child.state in ("given_up", "restarting"):
        return _Verdict(child.state, child.reason or child.state)
    alive = [v for row, v in zip(matches, seen, strict=True) if row.alive]
    if alive:
        return alive[0]
    if child is not None and child.state == "running":
        restarted = f", restart {child.restarts}" if child.restarts else ""
        return _Verdict("starting", f"started (pid {child.pid}{restarted}), not on Zenoh yet")
    if child is not None and child.state == "not_started":
        return _Verdict("missing", "not started yet")
    if seen:
        return seen[0]
    detail = "never started"
    if wanted.why is not None:
        detail += f" (needed: {wanted.why}; supervisor.services does not list it)"
    elif child is None:
        detail += " (not seen on Zenoh)"
    return _Verdict("missing", detail)


def _primary(matches: list[InstanceHealth], alive_timeout_s: float) -> InstanceHealth | None:
    """The instance that speaks for an expected service: a running one, else a live one, else
    the one heard from last."""
    if not matches:
        return None

    def rank(row: InstanceHealth) -> tuple[bool, bool, float]:
        running = _seen_verdict(row, alive_timeout_s).state == "running"
        age = row.status_age_s if row.status_age_s is not None else float("inf")
        return (not running, not row.alive, age)

    return min(matches, key=rank)


def _entry(
    row: InstanceHealth,
    verdict: _Verdict,
    reason: str | None,
    alive_timeout_s: float,
    expected: bool,
    child: ChildReport | None,
) -> dict[str, Any]:
    return {
        "service": row.service,
        "instance": row.instance,
        "alive": row.alive,
        "stale": row.status_age_s is None or row.status_age_s > alive_timeout_s,
        "status_age_s": row.status_age_s,
        "status": row.status.model_dump(mode="json", by_alias=True) if row.status else None,
        "expected": expected,
        "state": verdict.state,
        "reason": reason,
        "supervisor": _child_entry(child),
    }


def _absent_entry(
    wanted: ExpectedService, child: ChildReport | None, reason: str | None, verdict: _Verdict
) -> dict[str, Any]:
    return {
        "service": wanted.service,
        "instance": wanted.instance or (child.instance if child else None),
        "alive": False,
        "stale": True,
        "status_age_s": None,
        "status": None,
        "expected": True,
        "state": verdict.state,
        "reason": reason,
        "supervisor": _child_entry(child),
    }


def _child_entry(child: ChildReport | None) -> dict[str, Any] | None:
    if child is None:
        return None
    return child.model_dump(
        mode="json", include={"name", "state", "pid", "restarts", "exit_code", "last_error"}
    )
