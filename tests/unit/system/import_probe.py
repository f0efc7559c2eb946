"""Run one process's startup path in this fresh interpreter and report every module it imported.

    python import_probe.py run SERVICE CONFIG   # `fleetsight run SERVICE --config CONFIG`, built
    python import_probe.py up CONFIG            # `fleetsight up --config CONFIG`, built
    python import_probe.py script PATH          # a client script, imported (its main not run)

Each builds what the command builds (parser, system settings, the service with its models and
sources) and stops short of running loops or serving. The last stdout line is JSON:
``{"modules": [...], "packages": [...], "importers": {module: importer}}``: every module in
sys.modules, those of them that are packages, and for each module imported after the probe
started, the module whose code asked for it first (``None`` where no Python frame did), in import
order. Following importers from, say, ``cv2`` back to ``__main__`` gives the chain that pulled it
in.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import json
import sys
from collections.abc import Sequence
from types import FrameType, ModuleType

_IMPORT_MACHINERY = ("importlib", "_frozen_importlib", "<frozen", __name__)


class ImporterLog(importlib.abc.MetaPathFinder):
    """First on sys.meta_path: notes who asks for each module, then lets the real finders find
    it."""

    def __init__(self) -> None:
        self.importers: dict[str, str | None] = {}

    def find_spec(
        self,
        fullname: str,
        path: Sequence[str] | None,
        target: ModuleType | None = None,
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.importers:
            self.importers[fullname] = _importing_module(sys._getframe(1))
        return None


def _importing_module(frame: FrameType | None) -> str | None:
    while frame is not None:
        name = frame.f_globals.get("__name__", "")
        if not name.startswith(_IMPORT_MACHINERY):
            return str(name)
        frame = frame.f_back
    return None


def _isolated_session():  # noqa: ANN202 - zenoh.Session, imported late on purpose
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
    report = {"modules": sorted(modules), "packages": packages, "importers": log.importers}
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
