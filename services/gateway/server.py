"""`fleetsight run gateway`: the app under uvicorn, with its own Zenoh session."""

from __future__ import annotations

import gc
import logging

import uvicorn
import zenoh

from fleetsight.common.runtime import ServiceRuntime
from fleetsight.common.supervision import report_path_from_environment
from fleetsight.common.zenoh_session import open_session
from fleetsight.settings import FleetSightSettings

from .app import create_app
from .auth import check_exposure
from .bridge import SERVICE, ZenohBridge
from .history import TrackHistory
from .state import LiveState
from .streams import StreamHub
from .ws_protocol import bounded_websocket_protocol

log = logging.getLogger("fleetsight.gateway")


def serve(settings: FleetSightSettings, *, instance: str) -> int:
    """Serve until SIGINT/SIGTERM (uvicorn handles both); the process exit code."""
    zenoh_settings = settings.zenoh.for_service("gateway")
    with open_session(zenoh_settings) as session:  # closed on the way out, whatever happens
        server = build_server(settings, session, instance)
        # What exists now (FastAPI's routes, pydantic's schemas, the imported modules: ~80,000
        # objects) lives as long as the process: frozen out of the collector's reach, a full
        # collection walks only what came after (the track history, live messages) instead of
        # pausing every stream to walk all of it again.
        gc.freeze()
        scheme = "https" if settings.gateway.ssl_certfile else "http"
        log.info(
            "gateway listening on %s://%s:%d", scheme, settings.gateway.host, settings.gateway.port
        )
        server.run()
        return 0 if server.started else 1


def build_server(
    settings: FleetSightSettings, session: zenoh.Session, instance: str
) -> uvicorn.Server:
    """The app, its Zenoh bridge on ``session``, and the uvicorn server for them (not started).
    ConfigError for a non-loopback host without tokens (auth.check_exposure)."""
    check_exposure(settings.gateway)
    runtime = ServiceRuntime(
        session,
        SERVICE,
        instance,
        status_period_s=settings.status_period_s,
        ingress=settings.ingress,
    )
    gateway = settings.gateway
    history = TrackHistory(gateway.history_s, gateway.history_max_samples)
    bridge = ZenohBridge(runtime, LiveState(history, ingress=settings.ingress), StreamHub())
    config = uvicorn.Config(
        create_app(settings, bridge=bridge, supervisor_report=report_path_from_environment()),
        host=settings.gateway.host,
        port=settings.gateway.port,
        log_level=settings.log_level,
        access_log=False,
        ws=bounded_websocket_protocol(gateway.ws_send_buffer_bytes),
        ws_per_message_deflate=settings.gateway.ws_compression,
        ssl_certfile=settings.gateway.ssl_certfile,
        ssl_keyfile=settings.gateway.ssl_keyfile,
    )
    return uvicorn.Server(config)
