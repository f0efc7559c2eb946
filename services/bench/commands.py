"""`fleetsight bench demo`."""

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
    system_commands.register(registry)  # e2e, scaling, faults, soak


def _bench_demo(arguments: argparse.Namespace) -> int:
    from .demo import bench_demo

    bench_demo(arguments.seconds, arguments.json)
    return 0
