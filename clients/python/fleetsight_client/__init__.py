"""FleetSight's Python client: the gateway's REST endpoints and WebSocket streams, typed.

    from fleetsight_client import FleetSightClient
    with FleetSightClient("http://127.0.0.1:8000") as client:
        print(client.health().status)

See clients/python/README.md.
"""

from fleetsight_client.conventions import Convention
from fleetsight_client.errors import (
    AuthenticationError,
    FleetSightClientError,
    GatewayError,
    GatewayUnreachable,
    StreamRefused,
)
from fleetsight_client.models import (
    CameraSummary,
    Health,
    Pose,
    Poses,
    PoseSet,
    PosesMessage,
    ServiceStatus,
    Track,
    TrackLookup,
    Tracks,
    TrackSet,
    TracksMessage,
    Transform,
)
from fleetsight_client.rest import AsyncFleetSightClient, FleetSightClient
from fleetsight_client.streams import PoseStream, StreamOptions, TrackStream

__all__ = [
    "AsyncFleetSightClient",
    "AuthenticationError",
    "CameraSummary",
    "Convention",
    "FleetSightClient",
    "FleetSightClientError",
    "GatewayError",
    "GatewayUnreachable",
    "Health",
    "Pose",
    "PoseSet",
    "PoseStream",
    "Poses",
    "PosesMessage",
    "ServiceStatus",
    "StreamOptions",
    "StreamRefused",
    "Track",
    "TrackLookup",
    "TrackSet",
    "TrackStream",
    "Tracks",
    "TracksMessage",
    "Transform",
]
