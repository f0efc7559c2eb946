"""`fleetsight run | up | demo | clocks | healthcheck | schema | config check | config
zenoh-router`."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry
    from fleetsight.settings import FleetSightSettings

URL_TEMPLATE = "{scheme}://{host}:{port}"


def gateway_banner(settings: FleetSightSettings, demo: bool) -> str:
    """The line `up` prints once the gateway is configured: where to open it and, with tokens set,
    how (the page needs ?token= once; the token itself is never printed)."""
    gateway = settings.gateway
    scheme = "https" if gateway.ssl_certfile else "http"
    url = URL_TEMPLATE.format(scheme=scheme, host=gateway.host, port=gateway.port)
    banner = f"FleetSight is up: dashboard and gateway at {url} (API docs at {url}/docs)"
    if gateway.read_tokens or gateway.admin_tokens:
        banner += f"; tokens are set: open {url}/?token=<a read token> once in a browser"
        banner += ", and send 'Authorization: Bearer <token>' from clients"
    elif demo:
        banner += f"; try: curl {url}/v1/tracks"
    return banner


def register(registry: CommandRegistry) -> None:
    from fleetsight.runner import SERVICES

    run = registry.command("run", help="run one service in this process")
    run.add_argument("service", choices=SERVICES)
    run.add_argument("--config", help="YAML/TOML system config (FLEETSIGHT_* env overrides it)")
    run.add_argument("--instance", help="instance name (default: host-pid; camera: its id)")
    run.add_argument("--camera", help="camera service: which `cameras` entry (default: the first)")
    _add_profile(run)
    run.set_defaults(handler=_run)

    up = registry.command("up", help="run the router and every configured service, supervised")
    up.add_argument("--config", help="YAML/TOML system config (default: the built-in demo)")
    _add_profile(up)
    up.set_defaults(handler=_up)

    demo = registry.command("demo", help="`up` with the built-in demo config; prints the URL")
    _add_profile(demo)
    demo.set_defaults(handler=_demo)

    clocks = registry.command(
        "clocks",
        help="measure every running instance's clock offset from this host's (Zenoh ping)",
    )
    clocks.add_argument("--config", help="YAML/TOML system config: how to join the network")
    clocks.add_argument("--pings", type=int, default=5, help="pings per instance (best kept)")
    clocks.add_argument("--json", action="store_true", help="one JSON object per instance")
    clocks.add_argument(
        "--as",
        dest="identity",
        default="gateway",
        help="the service whose Zenoh identity to use where `{service}` names the credentials "
        "(default gateway: the policy lets it read every instance's housekeeping)",
    )
    clocks.add_argument(
        "--max-offset-ms",
        type=float,
        default=5.0,
        help="exit 1 if an offset is larger for certain (beyond half its round trip)",
    )
    clocks.set_defaults(handler=_clocks)

    health = registry.command(
        "healthcheck",
        help="exit 0 when the `fleetsight run` process PID runs (its own status over Zenoh): "
        "the containers' healthcheck",
    )
    health.add_argument("--pid", type=int, default=1, help="the process (default 1: a container)")
    health.add_argument("--timeout-s", type=float, default=5.0)
    health.set_defaults(handler=_healthcheck)

    schema = registry.command("schema", help="write the JSON Schemas of every message")
    schema.add_argument("--out", type=Path, help="directory (default: proto/schema)")
    schema.add_argument("--check", action="store_true", help="fail if the files are stale")
    schema.set_defaults(handler=_schema)

    check = registry.noun(
        "config",
        "check",
        help="validate a config file (with the FLEETSIGHT_* variables) and find the files it "
        "names, starting nothing",
    )
    check.add_argument("file", help="YAML, TOML or JSON system config")
    check.set_defaults(handler=_config_check)

    router = registry.noun(
        "config",
        "zenoh-router",
        help="print the Zenoh router config (JSON5) of a system config's `router` section: what "
        "the eclipse/zenoh image runs under docker-compose",
    )
    router.add_argument("file", help="YAML, TOML or JSON system config")
    router.set_defaults(handler=_config_zenoh_router)


def _add_profile(parser: argparse.ArgumentParser) -> None:
    from fleetsight.settings import PROFILES

    parser.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        help="a named set of defaults under the config's own values (`profile` in the file; "
        "this flag wins over it): accurate or fast (README, Performance)",
    )


def _use_profile(arguments: argparse.Namespace) -> None:
    """--profile as FLEETSIGHT_PROFILE: it overrides the file's `profile` as every variable
    does, and the children `up` starts inherit it."""
    import os

    if getattr(arguments, "profile", None):
        os.environ["FLEETSIGHT_PROFILE"] = arguments.profile


def load(config: str | None) -> FleetSightSettings:
    from fleetsight.common.settings import load_settings
    from fleetsight.settings import FleetSightSettings

    return load_settings(FleetSightSettings, config)


def _run(arguments: argparse.Namespace) -> int:
    from fleetsight.runner import run_service

    _use_profile(arguments)
    settings = load(arguments.config)
    logging.getLogger().setLevel(settings.log_level.upper())
    if arguments.service == "detector":
        settings = _with_instance_cameras(settings, arguments.instance)
    return run_service(
        arguments.service, settings, instance=arguments.instance, camera_id=arguments.camera
    )


def _with_instance_cameras(
    settings: FleetSightSettings, instance: str | None
) -> FleetSightSettings:
    """A detector named in `supervisor.detectors` takes that entry's cameras (`up` starts each
    one as `run detector --instance NAME`; a container or a hand-run process does the same)."""
    entry = settings.supervisor.detector_instance(instance)
    if entry is None:
        if settings.supervisor.detectors is not None:
            names = ", ".join(d.instance for d in settings.supervisor.detectors)
            logging.getLogger("fleetsight.run").warning(
                "detector instance %r is not in supervisor.detectors (%s): it takes "
                "detector.cameras (%s)",
                instance,
                names,
                settings.detector.cameras,
            )
        return settings
    detector = settings.detector.model_copy(update={"cameras": entry.cameras})
    return settings.model_copy(update={"detector": detector})


def _up(arguments: argparse.Namespace, *, demo: bool = False) -> int:
    import tempfile

    from .config_check import idle_cameras_note
    from .supervisor import Supervisor, child_specs

    _use_profile(arguments)
    settings = load(arguments.config)
    settings.require_calibrations()  # refused before any child starts
    banner = gateway_banner(settings, demo) if "gateway" in settings.supervisor.services else None
    # The children's states, for the gateway's health; gone with the supervisor.
    with tempfile.TemporaryDirectory(prefix="fleetsight-up-") as folder:
        supervisor = Supervisor(
            child_specs(settings, arguments.config),
            settings.supervisor.restart,
            banner=banner,
            report_path=Path(folder) / "children.json",
        )
        note = idle_cameras_note(settings)
        if note:
            supervisor.say(note)
        return supervisor.run()


def _demo(arguments: argparse.Namespace) -> int:
    arguments.config = None
    return _up(arguments, demo=True)


def _config_check(arguments: argparse.Namespace) -> int:
    from .config_check import check_config

    print(check_config(arguments.file))
    return 0


def _config_zenoh_router(arguments: argparse.Namespace) -> int:
    from fleetsight.common.zenoh_session import router_config_document

    settings = load(arguments.file)
    print(router_config_document(settings.router.zenoh_settings(settings.zenoh)))
    return 0


def _clocks(arguments: argparse.Namespace) -> int:
    import dataclasses
    import json

    from fleetsight.common.clock import measure_offsets
    from fleetsight.common.zenoh_session import open_session

    settings = load(arguments.config)
    with open_session(settings.zenoh.for_service(arguments.identity)) as session:
        offsets = measure_offsets(session, pings=arguments.pings)
    if not offsets:
        print("no FleetSight instance answered a clock ping")
        return 1
    # Beyond the limit for certain: the offset less its uncertainty (half the round trip), so a
    # busy machine's slow pings do not read as a clock error.
    worst = max(abs(o.offset_ms) - o.rtt_ms / 2 for o in offsets)
    for offset in offsets:
        if arguments.json:
            print(json.dumps(dataclasses.asdict(offset)))
        else:
            print(
                f"{offset.service:<9} {offset.instance:<16} offset {offset.offset_ms:+9.2f} ms "
                f"(± {offset.rtt_ms / 2:.2f} ms)"
            )
    if worst > arguments.max_offset_ms:
        print(
            f"clocks disagree by at least {worst:.1f} ms (> {arguments.max_offset_ms} ms): capture "
            "stamps from these hosts do not compare; synchronise them (README, 'Several hosts')"
        )
        return 1
    return 0


def _healthcheck(arguments: argparse.Namespace) -> int:
    from .healthcheck import check, read_cmdline, target_of

    target = target_of(read_cmdline(arguments.pid))
    problem = check(target, arguments.timeout_s)
    print(problem or f"{target.service} {target.instance} is running")
    return 1 if problem else 0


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
