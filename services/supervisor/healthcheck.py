"""`fleetsight healthcheck`: the container healthcheck (Docker HEALTHCHECK, Kubernetes probes).

It reads what the container runs from its main process's command line (PID 1 in a container:
`fleetsight run SERVICE --instance I --config C`), joins the Zenoh network as that service (the
same identity, so the access-control policy lets it read status), and waits for the instance's
own ServiceStatus: healthy when it says running. One HEALTHCHECK line serves every image and
service; the gateway's status is its HTTP server's, so this covers `/v1/health`'s process too.
"""

from __future__ import annotations

import argparse
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from fleetsight.common.errors import FleetSightError

if TYPE_CHECKING:
    import zenoh

    from fleetsight.settings import FleetSightSettings


@dataclass(frozen=True)
class Target:
    service: str
    instance: str
    config: str | None


def target_of(cmdline: list[str]) -> Target:
    """The service, instance and config of a `fleetsight run` command line."""
    if "run" not in cmdline:
        raise FleetSightError(f"not a `fleetsight run` process: {' '.join(cmdline)!r}")
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("service")
    parser.add_argument("--config")
    parser.add_argument("--instance")
    parser.add_argument("--camera")
    known, _ = parser.parse_known_args(cmdline[cmdline.index("run") + 1 :])
    instance = known.instance or (known.camera if known.service == "camera" else None)
    if instance is None:
        raise FleetSightError(
            f"{known.service} runs without --instance (its name is host-pid): no name to check"
        )
    return Target(known.service, instance, known.config)


def read_cmdline(pid: int) -> list[str]:
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError as error:
        raise FleetSightError(f"cannot read process {pid}'s command line: {error}") from error
    return [part.decode() for part in raw.split(b"\0") if part]


def check(target: Target, timeout_s: float) -> str | None:
    """None when the instance reported running within ``timeout_s``; otherwise why not."""
    from fleetsight.common.settings import load_settings
    from fleetsight.common.zenoh_session import open_session
    from fleetsight.proto import keys
    from fleetsight.proto.messages import ServiceStatus
    from fleetsight.settings import FleetSightSettings

    settings = load_settings(FleetSightSettings, target.config)
    zenoh_settings = settings.zenoh.for_service(target.service)
    if target.service == "router":
        zenoh_settings = zenoh_settings.model_copy(update={"connect": [_local(settings)]})
    seen: list[ServiceStatus] = []
    running = threading.Event()

    def on_status(sample: zenoh.Sample) -> None:
        status = ServiceStatus.model_validate_json(sample.payload.to_bytes())
        seen.append(status)
        if status.state == "running":
            running.set()

    with open_session(zenoh_settings) as session:
        session.declare_subscriber(keys.status_key(target.service, target.instance), on_status)
        if running.wait(timeout_s):
            return None
    if not seen:
        return f"no status from {target.service} {target.instance} in {timeout_s:g} s"
    return f"{target.service} {target.instance} is {seen[-1].state}: {seen[-1].detail}"


def _local(settings: FleetSightSettings) -> str:
    """The router's own first listen endpoint, dialled on this machine."""
    endpoint = settings.router.listen[0]
    protocol, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    return f"{protocol}/{'127.0.0.1' if host in ('0.0.0.0', '[::]') else host}:{port}"
