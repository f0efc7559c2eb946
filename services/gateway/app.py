"""The gateway's FastAPI application, built by a factory with its dependencies injected.

``create_app(settings)`` alone gives an app with an empty state (what the unit tests use);
``fleetsight run gateway`` passes a bridge that fills the state from Zenoh and, under
`fleetsight up`, the supervisor's report for /v1/health.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import version
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from fleetsight.common.runtime import StatusCounters
from fleetsight.settings import FleetSightSettings

from .auth import PUBLIC_PATHS, Access, AccessGuard
from .bridge import ZenohBridge
from .classes import RobotClasses, configured_classes
from .dependencies import GatewayContext
from .docs import install_offline_docs
from .errors import FailuresAsJson, RequestFailures, install_error_handlers
from .health import HealthSources
from .metrics import GatewayMetrics
from .preview import PreviewFrames, zenoh_subscriber
from .registry_store import RegistryStore
from .routers import cameras, health, metrics, poses, robots, streams, tracks
from .state import LiveState
from .streams import StreamHub

STATIC_DIR = Path(__file__).parent / "static"


def create_app(
    settings: FleetSightSettings,
    *,
    state: LiveState | None = None,
    hub: StreamHub | None = None,
    bridge: ZenohBridge | None = None,
    supervisor_report: Path | None = None,
    preview: PreviewFrames | None = None,
) -> FastAPI:
    live = bridge.state if bridge else (state or LiveState())
    hub = hub or (bridge.hub if bridge else StreamHub())
    gauges = hub.metrics or GatewayMetrics()
    hub.metrics = gauges
    live.observe = gauges.observe
    gauges.watch(live, settings.gateway.stale_camera_s)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        if bridge is not None:
            bridge.start(asyncio.get_running_loop())
        watcher = asyncio.create_task(_watch_stale(hub, settings.gateway.stale_camera_s))
        try:
            yield
        finally:
            watcher.cancel()
            if bridge is not None:
                bridge.stop()

    app = FastAPI(
        title="FleetSight gateway",
        version=version("fleetsight"),
        description="Tracks and 6D poses of every robot, over REST and WebSocket.",
        lifespan=lifespan,
        # Served by install_offline_docs from the package, not from a CDN.
        docs_url=None,
        redoc_url=None,
    )
    # Request failures count with the bridge's errors in the gateway's ServiceStatus.
    counters = bridge.runtime.counters if bridge else StatusCounters()
    classes = configured_classes(settings)  # once: reading the registry's YAML takes a while
    app.state.gateway = GatewayContext(
        settings=settings.gateway,
        live=live,
        hub=hub,
        classes=RobotClasses(classes),
        counters=counters,
        health=HealthSources.from_settings(settings, supervisor_report),
        clocks=bridge.clocks if bridge else None,
        system=settings,
        metrics=gauges,
        registry=RegistryStore(settings.pose.registry_file),
        preview=preview
        or PreviewFrames(zenoh_subscriber(bridge.runtime.session) if bridge is not None else None),
    )
    install_error_handlers(app)
    app.add_middleware(FailuresAsJson, failures=RequestFailures(counters))
    # Outside FailuresAsJson: a refused request never reaches a route. CORS outermost, so a
    # browser's preflight (no token in it) is answered before the guard (auth.py).
    access = Access(settings.gateway)
    app.add_middleware(AccessGuard, access=access)
    if settings.gateway.allowed_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=sorted(access.origins),
            allow_methods=["GET", "PUT"],
            allow_headers=["Authorization", "Content-Type"],
        )
    install_offline_docs(app)
    for module in (health, cameras, tracks, poses, robots, streams, metrics):
        app.include_router(module.router)

    _declare_classes(app, classes, bearer=access.enabled)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/", include_in_schema=False)
    def dashboard() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html")

    return app


async def _watch_stale(hub: StreamHub, stale_after_s: float) -> None:
    """Tell WebSocket clients when a camera falls silent (StreamHub.check_stale), checking a few
    times per timeout."""
    while True:
        await asyncio.sleep(min(0.25, stale_after_s / 4))
        hub.check_stale(stale_after_s)


def _declare_classes(app: FastAPI, classes: dict[int, str] | None, *, bearer: bool) -> None:
    """What the OpenAPI document says beyond the routes' signatures: the configured robot
    classes (ids and names) as the ``class`` parameter's values, so what it admits is what the
    filter accepts (a detector whose model names its classes, None, keeps the pattern: the classes
    come with the data); with tokens, the bearer scheme on every operation but /v1/health."""
    build = app.openapi
    values = None
    if classes is not None:
        values = ["", *(str(i) for i in sorted(classes)), *sorted(classes.values())]

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = build()
            for route, path in schema.get("paths", {}).items():
                for operation in path.values():
                    for parameter in operation.get("parameters", []):
                        if parameter.get("name") == "class" and values is not None:
                            parameter["schema"] = {"type": "string", "enum": values}
                    if bearer:
                        operation["security"] = [] if route in PUBLIC_PATHS else [{"bearer": []}]
            if bearer:
                schemes = schema.setdefault("components", {}).setdefault("securitySchemes", {})
                schemes["bearer"] = {"type": "http", "scheme": "bearer"}
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
