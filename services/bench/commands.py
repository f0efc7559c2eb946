"""`fleetsight bench demo`, `bench gateway` and `bench fuzz`; system_commands: the rest."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from . import system_commands

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry


def register(registry: CommandRegistry) -> None:
    demo = registry.noun("bench", "demo", help="time to first track and sustained rate of `demo`")
    demo.add_argument("--seconds", type=float, default=10.0, help="sampling window")
    demo.add_argument("--json", type=Path, help="write the figures to this file")
    demo.set_defaults(handler=_bench_demo)
    gateway = registry.noun(
        "bench",
        "gateway",
        help="WebSocket fan-out: delivery, latency and memory with stalled clients",
    )
    gateway.add_argument("--clients", type=int, default=100, help="live WebSocket clients")
    gateway.add_argument("--stalled", type=int, default=10, help="clients that never read")
    gateway.add_argument("--rate-hz", type=float, default=30.0, help="TrackSets per second")
    gateway.add_argument("--robots", type=int, default=10, help="tracks in each TrackSet")
    gateway.add_argument("--seconds", type=float, default=10.0, help="length of each phase")
    gateway.add_argument("--json", type=Path, help="write the figures to this file")
    gateway.set_defaults(handler=_bench_gateway)
    system_commands.register(registry)  # e2e, scaling, faults, soak
    fuzz = registry.noun(
        "bench", "fuzz", help="hostile input on every subscribed key and the gateway's REST/WS"
    )
    fuzz.add_argument("--examples", type=int, default=10_000, help="cases per key")
    fuzz.add_argument("--only", help="regular expression: the keys to fuzz, e.g. 'gateway:'")
    fuzz.add_argument("--seed", type=int, default=0, help="hypothesis seed")
    fuzz.add_argument("--json", type=Path, help="write the figures to this file")
    fuzz.add_argument(
        "--generation-only",
        action="store_true",
        help="draw the service keys' cases but hand them to no handler: the RSS baseline",
    )
    fuzz.set_defaults(handler=_bench_fuzz)


def _bench_demo(arguments: argparse.Namespace) -> int:
    from .demo import bench_demo

    bench_demo(arguments.seconds, arguments.json)
    return 0


def _bench_gateway(arguments: argparse.Namespace) -> int:
    from .gateway import bench_gateway

    bench_gateway(
        arguments.clients,
        arguments.stalled,
        arguments.rate_hz,
        arguments.robots,
        arguments.seconds,
        arguments.json,
    )
    return 0


def _bench_fuzz(arguments: argparse.Namespace) -> int:
    from .fuzz import bench_fuzz

    return bench_fuzz(
        arguments.examples,
        arguments.only,
        arguments.seed,
        arguments.json,
        arguments.generation_only,
    )
