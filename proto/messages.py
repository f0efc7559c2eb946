"""The wire contract: every message FleetSight publishes, as pydantic v2 models.

Everything except frame pixels travels as JSON (UTF-8) so a client in any language can read it
with the JSON Schemas in proto/schema/. Conventions (see proto/README.md):

* world frame: right-handed, Z up, floor at z = 0, metres;
* camera frame: OpenCV's (x right, y down, z forward), metres;
* rotations: unit quaternions ordered (x, y, z, w);
* image coordinates: pixels, origin at the top-left corner of the top-left pixel;
* times: integer nanoseconds of the Unix epoch (wall clock, comparable between hosts that run NTP).

This module imports nothing from the rest of FleetSight.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

CAMERA_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"
"""A camera id is one Zenoh key chunk: no '/', no wildcards, no leading '@'."""

CameraId = Annotated[str, Field(pattern=CAMERA_ID_PATTERN, examples=["cam0"])]
NonNegativeInt = Annotated[int, Field(ge=0)]
Nanoseconds = Annotated[int, Field(ge=0, description="Unix epoch time in nanoseconds")]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
QuaternionXYZW = Annotated[
    list[float], Field(min_length=4, max_length=4, description="unit quaternion (x, y, z, w)")
]

# Length caps: every list and string on the wire is bounded, so a message's size and the work it
# costs stay bounded whatever a publisher sends (the byte limits per key bound it first).
MAX_ITEMS = 1024
"""Detections, poses, failures, tracks or robots in one message."""
MAX_KEYPOINTS = 256
MAX_STAGES = 32
MAX_EMBEDDING = 1024
MAX_NAME = 64
"""Class, stage, solver, tracker and service names."""
ClassName = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
KeypointRow = Annotated[list[float], Field(max_length=3)]
MatrixRow = Annotated[list[float], Field(max_length=16)]


class WireModel(BaseModel):
    """Base of every wire model: unknown fields and non-finite numbers are refused."""

    model_config = ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        validate_by_name=True,
        validate_by_alias=True,
        serialize_by_alias=True,
    )


class Stage(WireModel):
    """One processing stage a message went through, stamped on the wall clock."""

    name: str = Field(min_length=1, max_length=MAX_NAME, examples=["detector"])
    start_ns: Nanoseconds
    end_ns: Nanoseconds

    @model_validator(mode="after")
    def _ends_after_start(self) -> Stage:
        if self.end_ns < self.start_ns:
            raise ValueError("end_ns is before start_ns")
        return self


class Envelope(WireModel):
    """Fields every message carries, so the age of any pose is traceable at every hop."""

    schema_: str = Field(alias="schema", description="message type and version")
    camera_id: CameraId
    seq: NonNegativeInt = Field(description="frame number at the camera")
    capture_ns: Nanoseconds = Field(description="capture time (mid-exposure where known)")
    stages: list[Stage] = Field(default_factory=list, max_length=MAX_STAGES)

    def with_stage(self, name: str, start_ns: int, end_ns: int) -> Self:
        """A copy whose stage list has one more entry."""
        return self.model_copy(
            update={"stages": [*self.stages, Stage(name=name, start_ns=start_ns, end_ns=end_ns)]}
        )


class FrameHeader(Envelope):
    """Sent as the Zenoh attachment of every frame sample; the payload holds the pixels."""

    # Each message pins `schema` to its own literal: a payload of one type published on
    # another type's key is refused by name, and a newer version is refused explicitly.
    schema_: Literal["fleetsight.frameheader.v1"] = Field(
        "fleetsight.frameheader.v1", alias="schema"
    )

    width: int = Field(gt=0, le=16384)
    height: int = Field(gt=0, le=16384)
    encoding: Literal["bgr8", "jpeg"] = Field(
        description="bgr8: raw rows of B,G,R bytes, height*width*3 long; jpeg: a JFIF file"
    )


def _check_box(box: list[float]) -> list[float]:
    x1, y1, x2, y2 = box
    if x2 < x1 or y2 < y1:
        raise ValueError("box must be [x1, y1, x2, y2] with x2 >= x1 and y2 >= y1")
    return box


class Detection(WireModel):
    """One robot found in one image."""

    class_id: NonNegativeInt
    class_name: ClassName
    score: float = Field(ge=0.0, le=1.0)
    box_xyxy: list[float] = Field(
        min_length=4, max_length=4, description="[x1, y1, x2, y2] in pixels"
    )
    keypoints: list[KeypointRow] = Field(
        default_factory=list,
        max_length=MAX_KEYPOINTS,
        description="K rows of [x_px, y_px, confidence 0..1], in the order of the robot type's "
        "keypoint names",
    )
    embedding: list[float] | None = Field(
        default=None,
        max_length=MAX_EMBEDDING,
        description="optional L2-normalised appearance embedding",
    )

    @field_validator("box_xyxy")
    @classmethod
    def _box_is_ordered(cls, box: list[float]) -> list[float]:
        return _check_box(box)

    @field_validator("keypoints")
    @classmethod
    def _keypoints_are_k_by_3(cls, rows: list[list[float]]) -> list[list[float]]:
        for row in rows:
            if len(row) != 3:
                raise ValueError("each keypoint is [x, y, confidence]")
            if not 0.0 <= row[2] <= 1.0:
                raise ValueError("keypoint confidence must lie in [0, 1]")
        return rows


class DetectionSet(Envelope):
    """All detections of one frame of one camera."""

    # Each message pins `schema` to its own literal: a payload of one type published on
    # another type's key is refused by name, and a newer version is refused explicitly.
    schema_: Literal["fleetsight.detectionset.v1"] = Field(
        "fleetsight.detectionset.v1", alias="schema"
    )

    image_width: int = Field(gt=0)
    image_height: int = Field(gt=0)
    detector: str = Field(
        max_length=256, description="which detector produced this, e.g. 'colour_blob'"
    )
    detections: list[Detection] = Field(default_factory=list, max_length=MAX_ITEMS)


class Transform(WireModel):
    """A rigid transform: the pose of a body expressed in a parent frame."""

    translation_m: Vector3
    rotation_xyzw: QuaternionXYZW

    @field_validator("rotation_xyzw")
    @classmethod
    def _unit_quaternion(cls, q: list[float]) -> list[float]:
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"quaternion must have unit norm, got {norm:.6f}")
        return q


# "unreliable": the estimator doubts the pose's orientation (a solve that turns or jumps away from
# its track, docs/pose.md): consumers must not take its orientation (the tracker does not).
PoseFlag = Literal[
    "ambiguous", "few_keypoints", "high_residual", "ground_plane_prior", "floor_solve", "unreliable"
]


class Pose(WireModel):
    """The 6D pose of one detected robot."""

    detection_index: NonNegativeInt = Field(description="index into the DetectionSet it came from")
    class_id: NonNegativeInt
    class_name: ClassName
    score: float = Field(ge=0.0, le=1.0)
    camera: Transform = Field(description="robot frame in the camera frame (OpenCV axes)")
    world: Transform | None = Field(
        default=None, description="robot frame in the world frame; null without a world calibration"
    )
    reprojection_error_px: float | None = Field(default=None, ge=0.0, description="RMSE, pixels")
    keypoints_used: NonNegativeInt = 0
    covariance: list[MatrixRow] | None = Field(
        default=None,
        max_length=6,
        description="6x6 covariance of (tx, ty, tz [m], rx, ry, rz [rad]) in the world frame",
    )
    flags: list[PoseFlag] = Field(default_factory=list, max_length=16)

    @field_validator("covariance")
    @classmethod
    def _six_by_six(cls, rows: list[list[float]] | None) -> list[list[float]] | None:
        if rows is not None and (len(rows) != 6 or any(len(r) != 6 for r in rows)):
            raise ValueError("covariance must be 6x6")
        return rows


class PoseFailure(WireModel):
    """A detection for which no pose was produced, and why."""

    detection_index: NonNegativeInt
    reason: str = Field(max_length=256)


class PoseSet(Envelope):
    """All poses solved for one frame of one camera."""

    # Each message pins `schema` to its own literal: a payload of one type published on
    # another type's key is refused by name, and a newer version is refused explicitly.
    schema_: Literal["fleetsight.poseset.v1"] = Field("fleetsight.poseset.v1", alias="schema")

    solver: str = Field(
        max_length=MAX_NAME, description="which solver produced this, e.g. 'planar'"
    )
    poses: list[Pose] = Field(default_factory=list, max_length=MAX_ITEMS)
    failures: list[PoseFailure] = Field(default_factory=list, max_length=MAX_ITEMS)


class Velocity(WireModel):
    linear_mps: Vector3 = Field(
        description="per second in the set's frame: m/s for world and camera sets; for image sets "
        "the box centre's px/s in x and y (third component 0)"
    )
    angular_radps: Vector3 = Field(description="rad/s about the track frame's axes")


TrackState = Literal["tentative", "confirmed", "lost"]


class Track(WireModel):
    """One tracked robot with an ID that stays stable over time."""

    track_id: NonNegativeInt = Field(description="unique within the tracker instance")
    class_id: NonNegativeInt
    class_name: ClassName
    state: TrackState
    pose: Transform | None = Field(default=None, description="smoothed pose in the set's frame")
    box_xyxy: list[float] | None = Field(
        default=None, min_length=4, max_length=4, description="image box, pixels"
    )
    velocity: Velocity | None = None
    covariance: list[MatrixRow] | None = Field(
        None,
        max_length=16,
        description="the tracker's state covariance (DeepSORT: 8x8, its state order in the docs)",
    )
    age: NonNegativeInt = Field(description="frames since the track was born")
    hits: NonNegativeInt = Field(description="frames in which it was matched")
    time_since_update: NonNegativeInt = Field(description="frames since its last match")


class TrackSet(Envelope):
    """The tracker's state after one frame of one camera."""

    # Each message pins `schema` to its own literal: a payload of one type published on
    # another type's key is refused by name, and a newer version is refused explicitly.
    schema_: Literal["fleetsight.trackset.v1"] = Field("fleetsight.trackset.v1", alias="schema")

    tracker: str = Field(
        max_length=MAX_NAME, description="which tracker produced this, e.g. 'nearest_neighbour'"
    )
    frame_id: Literal["world", "camera", "image"] = Field(
        description="frame of the tracks' poses: world when calibrated, else camera; image when "
        "only boxes are tracked"
    )
    tracks: list[Track] = Field(default_factory=list, max_length=MAX_ITEMS)


class ServiceStatus(Envelope):
    """Published about once a second by every service instance on fleetsight/@status/...

    camera_id is the camera the instance serves, or '*' for a service serving every camera;
    seq counts status messages; capture_ns is the time the status was taken.
    """

    # Each message pins `schema` to its own literal: a payload of one type published on
    # another type's key is refused by name, and a newer version is refused explicitly.
    schema_: Literal["fleetsight.servicestatus.v1"] = Field(
        "fleetsight.servicestatus.v1", alias="schema"
    )

    camera_id: str = Field(pattern=r"^(\*|[A-Za-z0-9][A-Za-z0-9_.-]{0,63})$")
    service: str = Field(min_length=1, max_length=MAX_NAME)
    # host-pid by default: room for a fully qualified host name.
    instance: str = Field(min_length=1, max_length=300)
    pid: NonNegativeInt
    host: str = Field(max_length=255)
    started_ns: Nanoseconds
    state: Literal["starting", "running", "degraded", "stopping"] = "running"
    fps: float = Field(ge=0.0, description="messages processed per second over the last period")
    processed: NonNegativeInt = 0
    dropped: NonNegativeInt = Field(0, description="inputs replaced by a newer one before use")
    rejected: NonNegativeInt = Field(0, description="inputs refused as invalid")
    rejected_by_reason: dict[Annotated[str, Field(max_length=MAX_NAME)], NonNegativeInt] = Field(
        default_factory=dict, max_length=64
    )
    errors: NonNegativeInt = Field(0, description="inputs whose processing raised unexpectedly")
    last_stage_ms: float | None = Field(None, ge=0.0, description="duration of the last stage")
    last_age_ms: float | None = Field(
        None, description="capture to publish of the last output, milliseconds"
    )
    detail: str = Field("", max_length=2000)


SCHEMA_TAGS: dict[str, type[Envelope]] = {}


class RobotTruth(WireModel):
    """What the simulator knows about one robot: the answer perception must find from pixels."""

    robot_id: NonNegativeInt
    class_id: NonNegativeInt
    class_name: ClassName
    world: Transform
    camera: Transform
    keypoints: list[KeypointRow] = Field(
        max_length=MAX_KEYPOINTS,
        description="K rows of [x_px, y_px, visibility]: 2 visible, 1 occluded, "
        "0 outside the image "
        "(x, y are -1 when the point is behind the camera)",
    )
    box_xyxy: list[float] | None = Field(
        None, min_length=4, max_length=4, description="null when the robot is out of view"
    )


class GroundTruthSet(Envelope):
    """Simulator only, on fleetsight/<camera>/groundtruth: read by benchmarks and the dashboard's
    compare-with-truth view, never by the detector, pose or tracker services."""

    schema_: Literal["fleetsight.groundtruthset.v1"] = Field(
        "fleetsight.groundtruthset.v1", alias="schema"
    )
    robots: list[RobotTruth] = Field(default_factory=list, max_length=MAX_ITEMS)


ALL_MESSAGES: tuple[type[Envelope], ...] = (
    FrameHeader,
    DetectionSet,
    PoseSet,
    TrackSet,
    ServiceStatus,
    GroundTruthSet,
)
"""Every top-level message type, in pipeline order; each has a JSON Schema in proto/schema/."""

SCHEMA_TAGS.update({m.model_fields["schema_"].default: m for m in ALL_MESSAGES})
"""Maps each `schema` value to its model."""
