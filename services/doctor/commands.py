"""`fleetsight doctor`: is the system healthy, and if not, what and why (checks.py)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

EXIT_OK = 0
EXIT_PROBLEMS = 1


def register(registry: CommandRegistry) -> None:
    doctor = registry.command(
        "doctor",
        help="check the router, every service's rate, drops, data age and clock, calibrations",
    )
    doctor.add_argument("--config", help="YAML/TOML system config (default: the built-in demo)")
    doctor.add_argument("--json", action="store_true", help="print one JSON document")
    doctor.add_argument(
        "--wait-s",
        type=float,
        default=None,
        help="how long to listen (default: 3 status periods, at least 2 s)",
    )
    doctor.add_argument("--max-age-ms", type=float, default=1000.0, help="data age limit")
    doctor.add_argument("--max-skew-ms", type=float, default=250.0, help="clock skew limit")
    doctor.add_argument("--max-calibration-age-days", type=float, default=365.0)
    doctor.add_argument(
        "--gateway",
        choices=("auto", "on", "off"),
        default="auto",
        help="ask the gateway's /v1/health at gateway.host:port (auto: when the config runs the "
        "gateway; token from FLEETSIGHT_GATEWAY_TOKEN if set)",
    )
    doctor.set_defaults(handler=_doctor)


def _doctor(arguments: argparse.Namespace) -> int:
    from fleetsight.common.settings import load_settings
    from fleetsight.settings import FleetSightSettings

    from .checks import Thresholds
    from .report import examine

    settings = load_settings(FleetSightSettings, arguments.config)
    thresholds = Thresholds(
        arguments.max_age_ms, arguments.max_skew_ms, arguments.max_calibration_age_days
    )
    window_s = arguments.wait_s or max(2.0, 3 * settings.status_period_s)
    gateway = {"auto": None, "on": True, "off": False}[arguments.gateway]
    report = examine(settings, thresholds, window_s, gateway)
    print(json.dumps(report, indent=1) if arguments.json else _text(report))
    return EXIT_OK if report["ok"] else EXIT_PROBLEMS


def _text(report: dict[str, Any]) -> str:
    lines = []
    for check in report["router"]:
        state = {True: "ok", False: f"FAILED: {check['error']}", None: check["error"]}
        lines.append(f"router {check['endpoint']}: {state[check['reachable']]}")
    if report["services"]:
        lines.append(f"services heard in {report['window_s']:g} s:")
        lines.append(
            f"  {'service':<9} {'instance':<24} {'state':<9} {'fps':>6} {'drop':>6} {'rej':>5} "
            f"{'err':>4} {'age ms':>7} {'clock ms':>8}"
        )
    for row in report["services"]:
        if not row["heard"]:
            lines.append(f"  {row['service']:<9} {row['instance']:<24} (alive, no status)")
            continue
        age = "-" if row["data_age_ms"] is None else f"{row['data_age_ms']:.0f}"
        lines.append(
            f"  {row['service']:<9} {row['instance']:<24} {row['state']:<9} {row['fps']:>6.1f} "
            f"{row['dropped']:>6} {row['rejected']:>5} {row['errors']:>4} {age:>7} "
            f"{row['clock_offset_ms']:>+8.1f}"
        )
    if report["gateway"] is not None:
        check = report["gateway"]
        verdict = check["status"] or f"FAILED: {check['error']}"
        lines.append(f"gateway {check['url']}: {verdict}")
    for problem in report["problems"]:
        lines.append(f"PROBLEM {problem['check']}: {problem['message']}")
    lines.append("ok" if report["ok"] else f"{len(report['problems'])} problem(s)")
    return "\n".join(lines)
