"""FastAPI dependencies: what a route needs, taken from the app the factory built."""

from __future__ import annotations

from typing import Annotated

from fastapi import Query, Request

from .conventions import Convention
from .params import parse_convention
from .state import LiveState
from .streams import StreamHub


def live_state(request: Request) -> LiveState:
    return request.app.state.live


def stream_hub(request: Request) -> StreamHub:
    return request.app.state.hub


def client_convention(
    frame: Annotated[str | None, Query(description="enu (default), ned or unity")] = None,
    quaternion: Annotated[str | None, Query(description="xyzw (default) or wxyz")] = None,
    units: Annotated[str | None, Query(description="m (default) or mm")] = None,
) -> Convention:
    """The client's coordinate convention from the query (see conventions.py)."""
    return parse_convention(frame, quaternion, units)
