"""`fleetsight bench demo` and `fleetsight bench fuzz`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry


def register(registry: CommandRegistry) -> None:
    demo = registry.noun("bench", "demo", help="time to first track and sustained rate of `demo`")
    demo.add_argument("--seconds", type=float, default=10.0, help="sampling window")
    demo.add_argument("--json", type=Path, help="write the figures to this file")
    demo.set_defaults(handler=_bench_demo)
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


def _bench_fuzz(arguments: argparse.Namespace) -> int:
    from .fuzz import bench_fuzz

    return bench_fuzz(
        arguments.examples,
        arguments.only,
        arguments.seed,
        arguments.json,
        arguments.generation_only,
    )
