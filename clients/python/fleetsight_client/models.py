"""Typed models of what the gateway sends: the wire contract (proto/schema/*.json) plus the REST
and WebSocket envelopes around it.

Field names, types and which fields are required follow the JSON Schemas exactly (the FleetSight
test suite checks it, tests/unit/clients/test_sdk_models.py). Two deliberate differences, because
this is a client and the server may be newer than it:

* unknown fields are kept, not refused (``extra="allow"``): a newer gateway may add fields (for
  example ``age_ms``) and an older SDK must still read its messages;
* a client may ask the gateway for another convention (``Convention``: ``units=mm`` renames
  ``translation_m`` to ``translation_mm`` and ``linear_mps`` to ``linear_mmps``;
  ``quaternion=wxyz`` renames ``rotation_xyzw`` to ``rotation_wxyz``). Each pair is one required
  field spelled one of two ways: exactly one of them must be present, and the properties
  ``translation``, ``rotation`` and ``quaternion_xyzw`` read whichever came.

Units: metres (or millimetres with ``units=mm``), seconds, radians; times are integer nanoseconds
of the Unix epoch; quaternions are unit quaternions, (x, y, z, w) unless ``quaternion=wxyz``.
"""

from __future__ import annotations

import time
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator


class WireModel(BaseModel):
    """Base of every SDK model: extra fields kept (forward compatible), names or aliases."""

    model_config = ConfigDict(extra="allow", populate_by_name=True, serialize_by_alias=True)


def _one_of(data: Any, first: str, second: str, where: str) -> Any:
    if isinstance(data, dict):
        present = [key for key in (first, second) if data.get(key) is not None]
        if len(present) != 1:
            raise ValueError(
                f"{where} needs exactly one of {first} or {second} (the client's convention "
                f"picks which), got {present or 'neither'}"
            )
    return data


class Stage(WireModel):
    name: str
    start_ns: int
    end_ns: int


class Transform(WireModel):
    """A rigid transform (a body's pose in a parent frame)."""

    translation_m: list[float] | None = None
    translation_mm: list[float] | None = None
    rotation_xyzw: list[float] | None = None
    rotation_wxyz: list[float] | None = None

    @model_validator(mode="before")
    @classmethod
    def _one_spelling_each(cls, data: Any) -> Any:
        _one_of(data, "translation_m", "translation_mm", "a transform")
        return _one_of(data, "rotation_xyzw", "rotation_wxyz", "a transform")

    @property
    def translation(self) -> list[float]:
        """(x, y, z) in the units the client asked for."""
        value = self.translation_m if self.translation_m is not None else self.translation_mm
        assert value is not None  # the validator guarantees one
        return value

    @property
    def translation_metres(self) -> list[float]:
        """(x, y, z) in metres, whichever units came."""
        if self.translation_m is not None:
            return self.translation_m
        return [v / 1000.0 for v in self.translation]

    @property
    def rotation(self) -> list[float]:
        """The quaternion in the order the client asked for."""
        value = self.rotation_xyzw if self.rotation_xyzw is not None else self.rotation_wxyz
        assert value is not None
        return value

    @property
    def quaternion_xyzw(self) -> list[float]:
        """(x, y, z, w), whichever order came."""
        if self.rotation_xyzw is not None:
            return self.rotation_xyzw
        w, x, y, z = self.rotation
        return [x, y, z, w]


class Velocity(WireModel):
    linear_mps: list[float] | None = None
    linear_mmps: list[float] | None = None
    angular_radps: list[float]

    @model_validator(mode="before")
    @classmethod
    def _one_spelling(cls, data: Any) -> Any:
        return _one_of(data, "linear_mps", "linear_mmps", "a velocity")


class Track(WireModel):
    track_id: int
    class_id: int
    class_name: str
    state: str
    """tentative, confirmed or lost (a string: a newer server may add states)."""
    pose: Transform | None = None
    box_xyxy: list[float] | None = None
    velocity: Velocity | None = None
    covariance: list[list[float]] | None = None
    age: int
    hits: int
    time_since_update: int


class ConventionInfo(WireModel):
    """Present on a set the gateway converted (any convention but the native one)."""

    frame: str
    quaternion: str
    units: str


class MessageSet(WireModel):
    """Fields every message carries."""

    schema_: str = Field("", alias="schema")
    camera_id: str
    seq: int
    capture_ns: int
    stages: list[Stage] = Field(default_factory=list)
    convention: ConventionInfo | None = None

    def age_ms(self, now_ns: int | None = None) -> float:
        """Capture to now on this host's wall clock, milliseconds (hosts should run NTP)."""
        return ((now_ns if now_ns is not None else time.time_ns()) - self.capture_ns) / 1e6


class TrackSet(MessageSet):
    schema_: str = Field("fleetsight.trackset.v1", alias="schema")
    tracker: str
    frame_id: str
    """world, camera or image: the frame of the tracks' poses."""
    tracks: list[Track] = Field(default_factory=list)


class Pose(WireModel):
    detection_index: int
    class_id: int
    class_name: str
    score: float
    camera: Transform
    world: Transform | None = None
    reprojection_error_px: float | None = None
    keypoints_used: int = 0
    covariance: list[list[float]] | None = None
    flags: list[str] = Field(default_factory=list)


class PoseFailure(WireModel):
    detection_index: int
    reason: str


class PoseSet(MessageSet):
    schema_: str = Field("fleetsight.poseset.v1", alias="schema")
    solver: str
    poses: list[Pose] = Field(default_factory=list)
    failures: list[PoseFailure] = Field(default_factory=list)


class ServiceStatus(MessageSet):
    schema_: str = Field("fleetsight.servicestatus.v1", alias="schema")
    service: str
    instance: str
    pid: int
    host: str
    started_ns: int
    state: str = "running"
    fps: float
    processed: int = 0
    dropped: int = 0
    rejected: int = 0
    rejected_by_reason: dict[str, int] = Field(default_factory=dict)
    errors: int = 0
    last_stage_ms: float | None = None
    last_age_ms: float | None = None
    detail: str = ""


# -- REST answers ------------------------------------------------------------------------------


class ServiceHealth(WireModel):
    service: str
    instance: str | None = None
    alive: bool
    stale: bool
    status_age_s: float | None = None
    status: ServiceStatus | None = None
    expected: bool
    state: str
    reason: str | None = None
    supervisor: dict[str, Any] | None = None


class Health(WireModel):
    """GET /v1/health."""

    status: str
    """ok, degraded or down."""
    reasons: list[str] = Field(default_factory=list)
    supervised: bool = False
    services: list[ServiceHealth] = Field(default_factory=list)


class CameraSummary(WireModel):
    """One row of GET /v1/cameras."""

    camera_id: str
    configured: bool | None = None
    """Whether the gateway's config names this camera (None: a gateway older than the field)."""
    last_seq: int | None = None
    last_capture_ns: int | None = None
    age_ms: float | None = None
    stale: bool | None = None
    """True: silent past the gateway's stale_camera_s; None: never heard from."""
    fps: float | None = None
    camera_state: str | None = None
    tracks: int = 0


class StaleCamera(WireModel):
    """A camera left out of ``sets`` because it has been silent past stale_camera_s."""

    camera_id: str
    last_capture_ns: int
    age_ms: float
    silent_s: float


class Tracks(WireModel):
    """GET /v1/tracks: the newest TrackSet per live camera."""

    count: int
    sets: list[TrackSet]
    age_ms: dict[str, float] = Field(default_factory=dict)
    """Camera id -> now - capture of its set, milliseconds."""
    stale: list[StaleCamera] = Field(default_factory=list)


class Poses(WireModel):
    """GET /v1/poses: the newest PoseSet per live camera."""

    count: int
    sets: list[PoseSet]
    age_ms: dict[str, float] = Field(default_factory=dict)
    stale: list[StaleCamera] = Field(default_factory=list)


class TrackLookup(WireModel):
    """GET /v1/tracks/{id}."""

    camera_id: str
    seq: int
    capture_ns: int
    frame_id: str
    age_ms: float | None = None
    stale: bool = False
    """True when the track's camera is silent: this is the last known track, not a live one."""
    track: Track


# -- WebSocket messages ------------------------------------------------------------------------


class StreamMessage(WireModel):
    type: str
    dropped: int = 0
    """Messages for this client replaced by newer ones since the previous one (latest-only)."""
    dropped_total: int = 0
    age_ms: float | None = None
    """Capture to send, where the gateway states it (newer gateways do)."""
    stale: bool = False
    """The gateway's flag for data older than its staleness bound (newer gateways send it)."""


class TracksMessage(StreamMessage):
    data: TrackSet


class PosesMessage(StreamMessage):
    data: PoseSet


# -- Newer REST answers (cameras/{id}, robots, history, poses/at) --------------------------------


class Intrinsics(WireModel):
    """Pinhole intrinsics in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float


class CameraInfo(WireModel):
    """GET /v1/cameras/{id}: the calibration the pose service solves with and what the camera last
    delivered. The calibration fields are None for a camera whose calibration is not known yet
    (the gateway then sends ``calibration: null``)."""

    camera_id: str
    source: str
    """The configured source type (sim, synthetic, video, ...)."""
    width: int | None = None
    height: int | None = None
    intrinsics: Intrinsics | None = None
    K: list[list[float]] | None = None
    """3x3 camera matrix, pixels."""
    distortion: list[float] | None = None
    """OpenCV order k1 k2 p1 p2 k3."""
    world_pose: Transform | None = None
    """The camera in the world (ENU metres, xyzw; camera axes OpenCV's: x right, y down, z
    forward)."""
    rms_px: float | None = None
    calibration_source: str | None = None
    fps: float | None = None
    camera_state: str | None = None
    last_seq: int | None = None
    last_capture_ns: int | None = None
    age_ms: float | None = None
    stale: bool | None = None
    """None: never heard from."""
    tracks: int = 0


class RobotSummary(WireModel):
    """One robot type of the registry, counted (GET /v1/robots' rows, PUT's answer)."""

    name: str
    class_id: int
    description: str = ""
    drive: str | None = None
    keypoints: int
    primitives: int


class DetectorClass(WireModel):
    class_id: int
    name: str


class DetectorInfo(WireModel):
    """Which robot types the configured detector finds: a type added over PUT reaches the pose
    service, but the detector only knows the types its model was trained on."""

    classes: list[DetectorClass] | None = None
    """None: the model file names its classes itself."""
    model: str
    knows_this_type: bool | None = None
    """Only on answers about one type; None when ``classes`` is None."""
    note: str = ""


class Robots(WireModel):
    """GET /v1/robots."""

    registry_file: str | None = None
    editable: bool
    """False when the gateway has no pose.registry_file (PUT answers 409)."""
    robots: list[RobotSummary]
    detector: DetectorInfo


class RobotDetail(WireModel):
    """GET /v1/robots/{name}. ``robot`` is the registry's RobotType as JSON (keypoints, skeleton,
    primitives; the body PUT takes back), kept a dict: its shape is the registry's, not the wire
    contract's."""

    robot: dict[str, Any]
    materials: dict[str, Any] = Field(default_factory=dict)
    detector: DetectorInfo


class RobotPut(WireModel):
    """PUT /v1/robots/{name}'s answer."""

    robot: RobotSummary
    created: bool
    registry_file: str
    taken_up_by: str = ""
    detector: DetectorInfo


class TrackSample(WireModel):
    """One sample of a track's history (native convention: world ENU, metres, xyzw; no
    covariance)."""

    capture_ns: int
    camera_id: str
    frame_id: str
    class_id: int
    class_name: str
    state: str
    pose: Transform | None = None
    box_xyxy: list[float] | None = None
    linear_mps: list[float] | None = None


class TrackHistory(WireModel):
    """GET /v1/tracks/{id}/history."""

    track_id: int
    since_ns: int
    until_ns: int
    history_s: float
    """How far back the gateway keeps samples."""
    count: int
    samples: list[TrackSample]


class RobotAt(WireModel):
    """One robot of GET /v1/poses/at: its pose interpolated between the samples ``before_ms``
    before and ``after_ms`` after the instant (0 and 0 with ``interpolated`` false on an exact
    hit); ``age_ms`` is now - t."""

    camera_id: str
    frame_id: str
    track_id: int
    class_id: int
    class_name: str
    pose: Transform
    interpolated: bool
    before_ms: float
    after_ms: float
    age_ms: float


class PosesAt(WireModel):
    """GET /v1/poses/at."""

    t_ns: int
    count: int
    robots: list[RobotAt]


# -- Partial stream items (fields=) ----------------------------------------------------------


class PartialTrack(WireModel):
    """A track of a stream opened with ``fields=``: only the asked fields are present, the others
    are None (every field is optional, unlike Track)."""

    track_id: int | None = None
    class_id: int | None = None
    class_name: str | None = None
    state: str | None = None
    pose: Transform | None = None
    box_xyxy: list[float] | None = None
    velocity: Velocity | None = None
    covariance: list[list[float]] | None = None
    age: int | None = None
    hits: int | None = None
    time_since_update: int | None = None


class PartialPose(WireModel):
    """A pose of a stream opened with ``fields=`` (see PartialTrack)."""

    detection_index: int | None = None
    class_id: int | None = None
    class_name: str | None = None
    score: float | None = None
    camera: Transform | None = None
    world: Transform | None = None
    reprojection_error_px: float | None = None
    keypoints_used: int | None = None
    covariance: list[list[float]] | None = None
    flags: list[str] | None = None


class PartialTrackSet(MessageSet):
    """A TrackSet whose tracks carry only the fields asked for (the set's own fields are whole)."""

    schema_: str = Field("fleetsight.trackset.v1", alias="schema")
    tracker: str
    frame_id: str
    tracks: list[PartialTrack] = Field(default_factory=list)


class PartialPoseSet(MessageSet):
    """A PoseSet whose poses carry only the fields asked for."""

    schema_: str = Field("fleetsight.poseset.v1", alias="schema")
    solver: str
    poses: list[PartialPose] = Field(default_factory=list)
    failures: list[PoseFailure] = Field(default_factory=list)


class PartialTracksMessage(StreamMessage):
    data: PartialTrackSet


class PartialPosesMessage(StreamMessage):
    data: PartialPoseSet
