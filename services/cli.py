"""The `fleetsight` command: one thin sub-command per verb."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from fleetsight.common.errors import FleetSightError

DEMO_URL_TEMPLATE = "http://{host}:{port}"


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    arguments = parser.parse_args(argv)
    logging.basicConfig(
        level=os.environ.get("FLEETSIGHT_LOG_LEVEL", "INFO").upper(),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S",
    )
    logging.getLogger("httpx").setLevel(logging.WARNING)
    try:
        return arguments.handler(arguments)
    except FleetSightError as error:
        print(f"fleetsight: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _parser() -> argparse.ArgumentParser:
    from fleetsight.runner import SERVICES

    parser = argparse.ArgumentParser(prog="fleetsight", description=__doc__)
    verbs = parser.add_subparsers(dest="verb", required=True)

    run = verbs.add_parser("run", help="run one service in this process")
    run.add_argument("service", choices=SERVICES)
    run.add_argument("--config", help="YAML/TOML system config (FLEETSIGHT_* env overrides it)")
    run.add_argument("--instance", help="instance name (default: host-pid; camera: its id)")
    run.add_argument("--camera", help="camera service: which `cameras` entry (default: the first)")
    run.set_defaults(handler=_run)

    up = verbs.add_parser("up", help="run the router and every configured service, supervised")
    up.add_argument("--config", help="YAML/TOML system config (default: the built-in demo)")
    up.set_defaults(handler=_up)

    demo = verbs.add_parser("demo", help="`up` with the built-in demo config; prints the URL")
    demo.set_defaults(handler=_demo)

    bench = verbs.add_parser("bench", help="benchmarks: print figures, optionally write JSON")
    benches = bench.add_subparsers(dest="bench", required=True)
    bench_demo = benches.add_parser("demo", help="time to first track and sustained rate of `demo`")
    bench_demo.add_argument("--seconds", type=float, default=10.0, help="sampling window")
    bench_demo.add_argument("--json", type=Path, help="write the figures to this file")
    bench_demo.set_defaults(handler=_bench_demo)

    schema = verbs.add_parser("schema", help="write the JSON Schemas of every message")
    schema.add_argument("--out", type=Path, help="directory (default: proto/schema)")
    schema.add_argument("--check", action="store_true", help="fail if the files are stale")
    schema.set_defaults(handler=_schema)
    return parser


def _load(config: str | None):
    from fleetsight.common.settings import load_settings
    from fleetsight.settings import FleetSightSettings

    return load_settings(FleetSightSettings, config)


def _run(arguments: argparse.Namespace) -> int:
    from fleetsight.runner import run_service

    settings = _load(arguments.config)
    logging.getLogger().setLevel(settings.log_level.upper())
    return run_service(
        arguments.service, settings, instance=arguments.instance, camera_id=arguments.camera
    )


def _up(arguments: argparse.Namespace, *, demo: bool = False) -> int:
    from fleetsight.supervisor.supervisor import Supervisor, child_specs

    settings = _load(arguments.config)
    url = DEMO_URL_TEMPLATE.format(host=settings.gateway.host, port=settings.gateway.port)
    banner = None
    if "gateway" in settings.supervisor.services:
        banner = f"FleetSight is up: gateway and dashboard at {url} (API docs at {url}/docs)"
        if demo:
            banner += f"; try: curl {url}/v1/tracks"
    supervisor = Supervisor(child_specs(settings, arguments.config), settings.supervisor.restart,
                            banner=banner)
    return supervisor.run()


def _demo(arguments: argparse.Namespace) -> int:
    arguments.config = None
    return _up(arguments, demo=True)


def _bench_demo(arguments: argparse.Namespace) -> int:
    from fleetsight.bench.demo import bench_demo

    bench_demo(arguments.seconds, arguments.json)
    return 0


def _schema(arguments: argparse.Namespace) -> int:
    from fleetsight.proto.schema_export import SCHEMA_DIR, stale_schemas, write_schemas

    directory = arguments.out or SCHEMA_DIR
    if arguments.check:
        stale = stale_schemas(directory)
        if stale:
            print(f"stale JSON Schemas in {directory}: {', '.join(stale)}; run `fleetsight schema`")
            return 1
        print(f"JSON Schemas in {directory} are up to date")
        return 0
    for path in write_schemas(directory):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
