"""`fleetsight run gateway`: the app under uvicorn, with its own Zenoh session."""

from __future__ import annotations

import logging

import uvicorn
import zenoh

from fleetsight.common.runtime import ServiceRuntime
from fleetsight.common.supervision import report_path_from_environment
from fleetsight.common.zenoh_session import open_session
from fleetsight.settings import FleetSightSettings

from .app import create_app
from .bridge import SERVICE, ZenohBridge
from .state import LiveState
from .streams import StreamHub

log = logging.getLogger("fleetsight.gateway")


def serve(settings: FleetSightSettings, *, instance: str) -> int:
    """Serve until SIGINT/SIGTERM (uvicorn handles both); the process exit code."""
    with open_session(settings.zenoh) as session:  # closed on the way out, whatever happens
        server = build_server(settings, session, instance)
        log.info("gateway listening on http://%s:%d", settings.gateway.host, settings.gateway.port)
        server.run()
        return 0 if server.started else 1


def build_server(
    settings: FleetSightSettings, session: zenoh.Session, instance: str
) -> uvicorn.Server:
    """The app, its Zenoh bridge on ``session``, and the uvicorn server for them (not started)."""
    runtime = ServiceRuntime(
        session,
        SERVICE,
        instance,
        status_period_s=settings.status_period_s,
        ingress=settings.ingress,
    )
    bridge = ZenohBridge(runtime, LiveState(settings.ingress), StreamHub())
    config = uvicorn.Config(
        create_app(settings, bridge=bridge, supervisor_report=report_path_from_environment()),
        host=settings.gateway.host,
        port=settings.gateway.port,
        log_level=settings.log_level,
        access_log=False,
        ws="websockets-sansio",
    )
    return uvicorn.Server(config)
