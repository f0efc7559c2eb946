"""FastAPI dependencies: what a route needs, taken from the app the factory built."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any

from fastapi import Query, Request
from starlette.requests import HTTPConnection

from fleetsight.common.clock import ClockWatch
from fleetsight.common.runtime import StatusCounters
from fleetsight.settings import FleetSightSettings

from .classes import RobotClasses
from .conventions import FRAMES, QUATERNION_ORDERS, UNITS, Convention
from .health import HealthSources
from .metrics import GatewayMetrics
from .params import (
    CAMERA_PATTERN_OR_EMPTY,
    CLASS_PATTERN,
    IDS_PATTERN,
    describe_choices,
    parse_class,
    parse_convention,
)
from .preview import PreviewFrames
from .registry_store import RegistryStore
from .settings import GatewaySettings
from .state import LiveState
from .streams import StreamHub

_NATIVE = Convention()


@dataclass(frozen=True)
class GatewayContext:
    """What every route shares, set once by create_app (as ``app.state.gateway``)."""

    settings: GatewaySettings
    live: LiveState
    hub: StreamHub
    classes: RobotClasses
    counters: StatusCounters
    """The gateway's status counters (its ServiceStatus with a bridge); errors counts the
    requests and WebSockets that failed inside the gateway."""
    health: HealthSources = HealthSources()
    clocks: ClockWatch | None = None
    """Clock offsets of every instance (with a bridge)."""
    system: FleetSightSettings | None = None
    """The whole config (cameras, robot registry file); None only in tests that need neither."""
    metrics: GatewayMetrics = field(default_factory=GatewayMetrics)
    registry: RegistryStore = field(default_factory=lambda: RegistryStore(None))
    preview: PreviewFrames = field(default_factory=PreviewFrames)


def gateway_context(connection: HTTPConnection) -> GatewayContext:
    """The context of the app serving this request or WebSocket."""
    context = connection.app.state.gateway
    if not isinstance(context, GatewayContext):
        raise TypeError("the gateway app was not built by create_app (no GatewayContext)")
    return context


def gateway_settings(request: Request) -> GatewaySettings:
    return gateway_context(request).settings


def live_state(request: Request) -> LiveState:
    return gateway_context(request).live


def class_filter(
    request: Request,
    class_: Annotated[
        str | None,
        Query(
            alias="class",
            description="class id or name; an unknown one is a 400 naming the known classes",
            json_schema_extra={"pattern": CLASS_PATTERN},
        ),
    ] = None,
) -> int | str | None:
    """The ``class`` query parameter, checked against the known robot classes (classes.py)."""
    context = gateway_context(request)
    return context.classes.check(parse_class(class_), context.live.classes_seen())


def gateway_metrics(request: Request) -> GatewayMetrics:
    return gateway_context(request).metrics


def system_settings(request: Request) -> FleetSightSettings:
    system = gateway_context(request).system
    if system is None:
        raise TypeError("the gateway app was built without the system settings")
    return system


def health_sources(request: Request) -> HealthSources:
    return gateway_context(request).health


def clock_watch(request: Request) -> ClockWatch | None:
    return gateway_context(request).clocks


def _choices(options: tuple[str, ...], default: str) -> Any:
    """A query parameter whose schema lists its values, "" (the default) among them (the handler
    still parses it, so a wrong value is a 400 naming the choices, like the WebSocket's close
    reason)."""
    return Query(
        description=describe_choices(options, default), json_schema_extra={"enum": ["", *options]}
    )


def client_convention(
    frame: Annotated[str | None, _choices(FRAMES, _NATIVE.frame)] = None,
    quaternion: Annotated[str | None, _choices(QUATERNION_ORDERS, _NATIVE.quaternion)] = None,
    units: Annotated[str | None, _choices(UNITS, _NATIVE.units)] = None,
) -> Convention:
    """The client's coordinate convention from the query (see conventions.py)."""
    return parse_convention(frame, quaternion, units)


CameraQuery = Query(
    description="only this camera", json_schema_extra={"pattern": CAMERA_PATTERN_OR_EMPTY}
)
IdsQuery = Query(
    description="track ids, comma separated", json_schema_extra={"pattern": IDS_PATTERN}
)
