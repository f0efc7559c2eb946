"""The `fleetsight` command: thin; each package registers its own sub-commands.

Verbs that several packages share (bench, eval, train, export, sim, calibrate) are named here; a
package's ``commands.py`` adds its commands with ``register(registry)`` (see CommandRegistry).
Command modules import nothing heavy at import time: handlers import what they need when they run
(tests/unit/system/test_process_imports.py checks what each service's process loads).

Exit codes, which `fleetsight up` acts on (a child's code decides whether it is restarted):

* 0: done, or stopped on request (SIGINT, SIGTERM);
* 1: failed while running, where trying again may help: a crash, a device that stopped, a Zenoh
  router that cannot be reached (TransportError);
* 2: cannot run as invoked or configured, so trying again cannot help until a person fixes it: a
  bad argument, config key or value, a missing or corrupt model or calibration file (every other
  FleetSightError: ConfigError, ModelError, ...). One line on stderr, no traceback;
* 130: interrupted by Ctrl-C before a handler took over the signal.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeAlias

from fleetsight.common.errors import FleetSightError, TransportError

SHARED_VERBS = {
    "bench": "benchmarks: print figures, optionally write JSON",
    "eval": "accuracy evaluations: print tables, optionally write JSON",
    "train": "train a model",
    "export": "export a model to another format",
    "sim": "the simulated arena: export sequences with ground truth",
    "calibrate": "camera calibration",
    "config": "the system configuration",
}
EXIT_FAILED = 1
EXIT_CONFIG = 2
"""The exit code of a usage or configuration error (see the module's docstring)."""
COMMAND_MODULES = (
    "fleetsight.supervisor.commands",
    "fleetsight.bench.commands",
    "fleetsight.arena.commands",
    "fleetsight.detector.commands",
    "fleetsight.detector.eval_commands",
    "fleetsight.tracker.commands",
    "fleetsight.pose.commands",
    "fleetsight.doctor.commands",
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
    except TransportError as error:
        print(f"fleetsight: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except FleetSightError as error:
        print(f"fleetsight: error: {error}", file=sys.stderr)
        return EXIT_CONFIG
    except KeyboardInterrupt:
        return 130


def package_version() -> str:
    """The installed distribution's version (pyproject.toml's, as pip installed it)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fleetsight")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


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
    parser.add_argument("--version", action="version", version=f"fleetsight {package_version()}")
    registry = CommandRegistry(parser.add_subparsers(dest="verb", required=True, metavar="COMMAND"))
    for module in COMMAND_MODULES:
        importlib.import_module(module).register(registry)
    return parser


if __name__ == "__main__":
    sys.exit(main())
