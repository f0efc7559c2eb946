"""FastAPI dependencies: what a route needs, taken from the app the factory built."""

from __future__ import annotations

from fastapi import Request

from .state import LiveState
from .streams import StreamHub


def live_state(request: Request) -> LiveState:
    return request.app.state.live


def stream_hub(request: Request) -> StreamHub:
    return request.app.state.hub
