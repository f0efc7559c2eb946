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
    CameraInfo,
    CameraSummary,
    DetectorInfo,
    Health,
    PartialPose,
    PartialPosesMessage,
    PartialTrack,
    PartialTracksMessage,
    Pose,
    Poses,
    PosesAt,
    PoseSet,
    PosesMessage,
    RobotAt,
    RobotDetail,
    RobotPut,
    Robots,
    RobotSummary,
    ServiceStatus,
    Track,
    TrackHistory,
    TrackLookup,
    Tracks,
    TrackSample,
    TrackSet,
    TracksMessage,
    Transform,
)
from fleetsight_client.rest import AsyncFleetSightClient, FleetSightClient
from fleetsight_client.streams import (
    PartialPoseStream,
    PartialTrackStream,
    PoseStream,
    StreamOptions,
    TrackStream,
)

__all__ = [
    "AsyncFleetSightClient",
    "AuthenticationError",
    "CameraInfo",
    "CameraSummary",
    "Convention",
    "DetectorInfo",
    "FleetSightClient",
    "FleetSightClientError",
    "GatewayError",
    "GatewayUnreachable",
    "Health",
    "PartialPose",
    "PartialPoseStream",
    "PartialPosesMessage",
    "PartialTrack",
    "PartialTrackStream",
    "PartialTracksMessage",
    "Pose",
    "PoseSet",
    "PoseStream",
    "Poses",
    "PosesAt",
    "PosesMessage",
    "RobotAt",
    "RobotDetail",
    "RobotPut",
    "RobotSummary",
    "Robots",
    "ServiceStatus",
    "StreamOptions",
    "StreamRefused",
    "Track",
    "TrackHistory",
    "TrackLookup",
    "TrackSample",
    "TrackSet",
    "TrackStream",
    "Tracks",
    "TracksMessage",
    "Transform",
]
