"""The gateway's FastAPI application, built by a factory with its dependencies injected.

``create_app(settings)`` alone gives an app with an empty state (what the unit tests use);
``fleetsight run gateway`` passes a bridge that fills the state from Zenoh.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import version

from fastapi import FastAPI
from fastapi.responses import HTMLResponse

from fleetsight.settings import FleetSightSettings

from .bridge import ZenohBridge
from .errors import install_error_handlers
from .routers import health, poses, streams, tracks
from .state import LiveState
from .streams import StreamHub

_INDEX = """<!doctype html><html><head><meta charset="utf-8"><title>FleetSight</title></head>
<body style="font-family: sans-serif"><h1>FleetSight gateway</h1><ul>
<li><a href="/docs">API documentation (OpenAPI)</a></li><li><a href="/v1/health">/v1/health</a></li>
<li><a href="/v1/cameras">/v1/cameras</a></li><li><a href="/v1/tracks">/v1/tracks</a></li>
<li><a href="/v1/poses">/v1/poses</a></li><li>WebSocket: /v1/stream/tracks, /v1/stream/poses</li>
</ul></body></html>"""


def create_app(
    settings: FleetSightSettings,
    *,
    state: LiveState | None = None,
    hub: StreamHub | None = None,
    bridge: ZenohBridge | None = None,
) -> FastAPI:
    state = state or LiveState()
    hub = hub or (bridge.hub if bridge else StreamHub())

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        if bridge is not None:
            bridge.start(asyncio.get_running_loop())
        try:
            yield
        finally:
            if bridge is not None:
                bridge.stop()

    app = FastAPI(
        title="FleetSight gateway",
        version=version("fleetsight"),
        description="Tracks and 6D poses of every robot, over REST and WebSocket.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.live = bridge.state if bridge else state
    app.state.hub = hub
    install_error_handlers(app)
    for module in (health, tracks, poses, streams):
        app.include_router(module.router)

    @app.get("/", include_in_schema=False)
    def index() -> HTMLResponse:
        return HTMLResponse(_INDEX)

    return app
