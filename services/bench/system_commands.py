"""`fleetsight bench e2e | scaling | faults | soak`: benches of the whole system as processes."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry


def register(registry: CommandRegistry) -> None:
    e2e = registry.noun(
        "bench", "e2e", help="the service chain as processes: fps, latency, stage costs, CPU, RSS"
    )
    e2e.add_argument("--only", action="append", metavar="NAME", help="one configuration (repeat)")
    e2e.add_argument("--seconds", type=float, default=15.0, help="measured window per config")
    e2e.add_argument("--warmup", type=float, default=5.0, help="seconds after the first tracks")
    e2e.add_argument("--json", type=Path, help="write the figures here (and the plot beside it)")
    e2e.add_argument("--plot", type=Path, help="latency histogram PNG")
    e2e.add_argument(
        "--profile",
        action="append",
        choices=_profiles(),
        help="run each configuration under this config profile (repeat for several; default: "
        "the defaults alone)",
    )
    e2e.set_defaults(handler=_e2e)

    scaling = registry.noun(
        "bench", "scaling", help="each stage's per-frame cost against robots and cameras"
    )
    scaling.add_argument("--seconds", type=float, default=8.0, help="measured window per config")
    scaling.add_argument("--warmup", type=float, default=4.0, help="seconds after first tracks")
    scaling.add_argument("--robots", type=int, nargs="+", default=None, help="robot counts")
    scaling.add_argument("--cameras", type=int, nargs="+", default=None, help="camera counts")
    scaling.add_argument("--json", type=Path, help="write the rows here (and the plot beside it)")
    scaling.add_argument("--plot", type=Path, help="PNG of cost against robots and cameras")
    scaling.add_argument("--profile", choices=_profiles(), help="config profile (default: none)")
    scaling.set_defaults(handler=_scaling)

    faults = registry.noun(
        "bench", "faults", help="recovery times: SIGKILL each service, the router, SIGSTOP"
    )
    faults.add_argument("--only", action="append", metavar="FAULT", help="one fault (repeat)")
    faults.add_argument("--json", type=Path, help="write the recovery times here")
    faults.set_defaults(handler=_faults)

    soak = registry.noun("bench", "soak", help="a long run: RSS growth, backlog, latency trend")
    soak.add_argument("--minutes", type=float, default=30.0, help="length of the run")
    soak.add_argument("--warmup-minutes", type=float, default=None, help="default: 10 % of it")
    soak.add_argument("--only", default="vga-5", metavar="NAME", help="an e2e configuration")
    soak.add_argument("--json", type=Path, help="write the series and figures here")
    soak.add_argument("--plot", type=Path, help="PNG of RSS and latency over time")
    soak.add_argument("--profile", choices=_profiles(), help="config profile (default: none)")
    soak.set_defaults(handler=_soak)


def _profiles() -> list[str]:
    from fleetsight.settings import PROFILES

    return sorted(PROFILES)


def _e2e(arguments: argparse.Namespace) -> int:
    from .e2e import bench_e2e

    bench_e2e(
        arguments.only,
        arguments.seconds,
        arguments.warmup,
        arguments.json,
        arguments.plot,
        profiles=arguments.profile or [None],
    )
    return 0


def _scaling(arguments: argparse.Namespace) -> int:
    from .scaling import CAMERAS, ROBOTS, bench_scaling

    bench_scaling(
        arguments.seconds,
        arguments.warmup,
        arguments.robots or ROBOTS,
        arguments.cameras or CAMERAS,
        arguments.json,
        arguments.plot,
        arguments.profile,
    )
    return 0


def _faults(arguments: argparse.Namespace) -> int:
    from .faults import bench_faults

    bench_faults(arguments.only, arguments.json)
    return 0


def _soak(arguments: argparse.Namespace) -> int:
    from .soak import bench_soak

    bench_soak(
        arguments.minutes,
        arguments.warmup_minutes,
        arguments.only,
        arguments.json,
        arguments.plot,
        arguments.profile,
    )
    return 0
