"""The `fleetsight` command: thin; each package registers its own sub-commands.

Verbs that several packages share (bench, eval, train, export, sim, calibrate) are named here; a
package's ``commands.py`` adds its commands with ``register(registry)`` (see CommandRegistry).
Command modules import nothing heavy at import time: handlers import what they need when they run
(tests/unit/system/test_process_imports.py checks what each service's process loads).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeAlias

from fleetsight.common.errors import FleetSightError

SHARED_VERBS = {
    "bench": "benchmarks: print figures, optionally write JSON",
    "eval": "accuracy evaluations: print tables, optionally write JSON",
    "train": "train a model",
    "export": "export a model to another format",
    "sim": "the simulated arena: export sequences with ground truth",
    "calibrate": "camera calibration",
}
COMMAND_MODULES = (
    "fleetsight.supervisor.commands",
    "fleetsight.bench.commands",
    "fleetsight.arena.commands",
    "fleetsight.detector.commands",
    "fleetsight.detector.eval_commands",
    "fleetsight.tracker.commands",
    "fleetsight.pose.commands",
)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    logging.basicConfig(
        level=os.environ.get("FLEETSIGHT_LOG_LEVEL", "INFO").upper(),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    logging.getLogger("httpx").setLevel(logging.WARNING)
    handler: Callable[[argparse.Namespace], int] = arguments.handler
    try:
        return handler(arguments)
    except FleetSightError as error:
        print(f"fleetsight: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if TYPE_CHECKING:  # argparse's class is generic only in typeshed
    _Subcommands: TypeAlias = argparse._SubParsersAction[argparse.ArgumentParser]


class CommandRegistry:
    """Where command modules add their commands: top-level ones, or nouns under a shared verb."""

    def __init__(self, top: _Subcommands) -> None:
        self._top = top
        self._verbs: dict[str, _Subcommands] = {}

    def command(self, name: str, help: str) -> argparse.ArgumentParser:
        return self._top.add_parser(name, help=help)

    def noun(self, verb: str, name: str, help: str) -> argparse.ArgumentParser:
        """`fleetsight <verb> <name>`; the verb appears once some module registers under it."""
        if verb not in self._verbs:
            self._verbs[verb] = self._top.add_parser(verb, help=SHARED_VERBS[verb]).add_subparsers(
                dest=f"{verb}_what", required=True, metavar="WHAT"
            )
        return self._verbs[verb].add_parser(name, help=help)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fleetsight", description="FleetSight: camera-based motion capture for robot fleets."
    )
    registry = CommandRegistry(parser.add_subparsers(dest="verb", required=True, metavar="COMMAND"))
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(registry)
    return parser


if __name__ == "__main__":
    sys.exit(main())
