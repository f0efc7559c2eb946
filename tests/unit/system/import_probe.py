"""Run one process's startup path in this fresh interpreter and report every module it imported.

    python import_probe.py run SERVICE CONFIG   # `fleetsight run SERVICE --config CONFIG`, built
    python import_probe.py up CONFIG            # `fleetsight up --config CONFIG`, built
    python import_probe.py script PATH          # a client script, imported (its main not run)

Each builds what the command builds (parser, system settings, the service with its models and
sources) and stops short of running loops or serving. The last stdout line is JSON:
``{"modules": [...], "packages": [...], "importers": {module: importer}, "requested": {...}}``:
every module in sys.modules, those of them that are packages, and for each module imported after
the probe started, the module whose code asked for it first (``None`` where no Python frame did),
in import order. Following importers from, say, ``cv2`` back to ``__main__`` gives the chain that
pulled it in. A package imported on the way to one of its submodules also gets, in "requested",
the submodule its importer asked for (``fleetsight.arena`` for ``fleetsight.arena.commands``).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import json
import sys
from collections.abc import Sequence
from types import FrameType, ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported by the scenarios themselves, after the log starts
    import zenoh

_IMPORT_MACHINERY = ("importlib", "_frozen_importlib", "_frozen_importlib_external")


class ImporterLog(importlib.abc.MetaPathFinder):
    """First on sys.meta_path: notes who asks for each module, then lets the real finders find
    it."""

    def __init__(self) -> None:
        self.importers: dict[str, str | None] = {}
        self.requested: dict[str, str] = {}

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.importers:
            importer, requested = _importing_module(sys._getframe(1))
            self.importers[fullname] = importer
            if requested not in (None, fullname):
                self.requested[fullname] = requested
        return None


def _importing_module(frame: FrameType | None) -> tuple[str | None, str | None]:
    """The first module outside the import machinery up the stack, and the module it asked for
    (the outermost ``_find_and_load``'s name: a parent package is loaded on the way to it)."""
    requested = None
    while frame is not None:
        name = str(frame.f_globals.get("__name__", ""))
        if name.split(".")[0] not in _IMPORT_MACHINERY:
            return name, requested
        if frame.f_code.co_name == "_find_and_load":
            requested = frame.f_locals.get("name", requested)
        frame = frame.f_back
    return None, requested


def _isolated_session() -> zenoh.Session:
    """A Zenoh peer on an ephemeral loopback port: the services' constructors may declare
    subscribers, and nothing must leave this process."""
    from fleetsight.common.settings import ZenohSettings
    from fleetsight.common.zenoh_session import open_session

    return open_session(ZenohSettings(mode="peer", connect=[], listen=["tcp/127.0.0.1:0"]))


def build_service(service: str, config: str) -> None:
    """What `fleetsight run SERVICE --config CONFIG` does before its loop starts."""
    from fleetsight.cli import build_parser

    build_parser()
    from fleetsight.common.runtime import ServiceRuntime
    from fleetsight.runner import service_loop
    from fleetsight.supervisor.commands import load

    settings = load(config)
    with _isolated_session() as session:
        if service == "gateway":
            from fleetsight.gateway.server import build_server

            build_server(settings, session, "probe").config.load()
            return
        camera = settings.camera(None) if service == "camera" else None
        runtime = ServiceRuntime(
            session, service, "probe", camera_scope=camera.id if camera else "*"
        )
        service_loop(service, runtime, settings, None)
        runtime.close()


def build_supervisor(config: str) -> None:
    """What `fleetsight up --config CONFIG` does before it starts its children."""
    from fleetsight.cli import build_parser

    build_parser()
    from fleetsight.supervisor.commands import load
    from fleetsight.supervisor.supervisor import Supervisor, child_specs

    settings = load(config)
    Supervisor(child_specs(settings, config), settings.supervisor.restart)


def import_script(path: str) -> None:
    import runpy

    runpy.run_path(path, run_name="client_under_test")


def main(argv: list[str]) -> int:
    log = ImporterLog()
    sys.meta_path.insert(0, log)
    command, *arguments = argv
    if command == "run":
        build_service(*arguments)
    elif command == "up":
        build_supervisor(*arguments)
    elif command == "script":
        import_script(*arguments)
    else:
        raise SystemExit(f"unknown probe command {command!r}")
    sys.meta_path.remove(log)
    modules = dict(sys.modules)
    packages = sorted(name for name, module in modules.items() if hasattr(module, "__path__"))
    report = {
        "modules": sorted(modules),
        "packages": packages,
        "importers": log.importers,
        "requested": log.requested,
    }
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
