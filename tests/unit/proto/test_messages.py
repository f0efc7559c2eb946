import json
import math

import pytest
from pydantic import ValidationError

from fleetsight.common.codec import decode_message, encode_message
from fleetsight.common.errors import InvalidMessage, NonFiniteValue, NotJson, WrongSchema
from fleetsight.proto.messages import (
    SCHEMA_TAGS,
    Detection,
    DetectionSet,
    FrameHeader,
    Pose,
    PoseSet,
    ServiceStatus,
    Stage,
    Track,
    TrackSet,
    Transform,
)

IDENTITY = Transform(translation_m=[1.0, 2.0, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])


def track_set(**overrides) -> TrackSet:
    fields = dict(
        camera_id="cam0",
        seq=7,
        capture_ns=1_000,
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=3,
                class_id=0,
                class_name="robot",
                state="confirmed",
                pose=IDENTITY,
                age=4,
                hits=4,
                time_since_update=0,
            )
        ],
    )
    fields.update(overrides)
    return TrackSet(**fields)


def test_round_trip_uses_schema_alias():
    message = track_set()
    payload = encode_message(message)
    assert json.loads(payload)["schema"] == "fleetsight.trackset.v1"
    assert decode_message(payload, TrackSet) == message


def test_every_message_has_its_own_schema_tag():
    assert set(SCHEMA_TAGS) == {
        "fleetsight.frameheader.v1",
        "fleetsight.detectionset.v1",
        "fleetsight.poseset.v1",
        "fleetsight.trackset.v1",
        "fleetsight.servicestatus.v1",
        "fleetsight.groundtruthset.v1",
    }


@pytest.mark.parametrize(
    "payload, error",
    [
        (b"\x00\xff\x13random", NotJson),
        (b'{"schema": "fleetsight.trackset.v1", "camera_id": "cam0"', NotJson),
        (b"[1, 2, 3]", InvalidMessage),
    ],
)
def test_garbage_is_rejected_with_a_reason(payload, error):
    with pytest.raises(error):
        decode_message(payload, TrackSet)


def test_wrong_schema_version_is_named():
    payload = encode_message(track_set()).replace(b"trackset.v1", b"trackset.v2")
    with pytest.raises(WrongSchema, match="expected schema 'fleetsight.trackset.v1'"):
        decode_message(payload, TrackSet)


def test_a_message_of_another_type_is_wrong_schema():
    poses = PoseSet(camera_id="cam0", seq=1, capture_ns=1, solver="x")
    with pytest.raises(WrongSchema):
        decode_message(encode_message(poses), TrackSet)


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity"])
def test_non_finite_numbers_are_refused(literal):
    payload = encode_message(track_set()).replace(b"[1.0,2.0,0.0]", b"[" + literal + b",2.0,0.0]")
    with pytest.raises(NonFiniteValue):
        decode_message(payload, TrackSet)


def test_unknown_field_is_refused():
    data = json.loads(encode_message(track_set()))
    data["tracks"][0]["colour"] = "red"
    with pytest.raises(InvalidMessage, match="tracks.0.colour"):
        decode_message(json.dumps(data).encode(), TrackSet)


@pytest.mark.parametrize("camera_id", ["", "a/b", "*", "@alive", "x" * 65, "cam 0"])
def test_camera_ids_must_be_one_key_chunk(camera_id):
    with pytest.raises(ValidationError):
        track_set(camera_id=camera_id)


def test_detection_shapes_are_checked():
    good = dict(
        class_id=0, class_name="r", score=0.9, box_xyxy=[0, 0, 10, 10], keypoints=[[1.0, 2.0, 0.5]]
    )
    Detection(**good)
    for bad in (
        {"box_xyxy": [10, 0, 0, 10]},
        {"box_xyxy": [0, 0, 1]},
        {"keypoints": [[1.0, 2.0]]},
        {"keypoints": [[1.0, 2.0, 1.5]]},
        {"score": 1.2},
        {"score": math.nan},
    ):
        with pytest.raises(ValidationError):
            Detection(**{**good, **bad})


def test_quaternions_must_be_unit():
    with pytest.raises(ValidationError, match="unit norm"):
        Transform(translation_m=[0, 0, 0], rotation_xyzw=[0, 0, 0, 2])


def test_covariance_must_be_6x6():
    fields = dict(detection_index=0, class_id=0, class_name="r", score=1.0, camera=IDENTITY)
    Pose(**fields, covariance=[[0.0] * 6] * 6)
    with pytest.raises(ValidationError, match="6x6"):
        Pose(**fields, covariance=[[0.0] * 6] * 5)


def test_stage_end_before_start_is_refused():
    with pytest.raises(ValidationError):
        Stage(name="x", start_ns=10, end_ns=5)


def test_with_stage_appends_and_keeps_original():
    header = FrameHeader(camera_id="cam0", seq=0, capture_ns=5, width=4, height=3, encoding="bgr8")
    staged = header.with_stage("camera", 5, 9)
    assert header.stages == [] and [s.name for s in staged.stages] == ["camera"]


def test_status_accepts_star_camera_scope():
    ServiceStatus(
        camera_id="*",
        seq=1,
        capture_ns=1,
        service="detector",
        instance="a",
        pid=1,
        host="h",
        started_ns=1,
        fps=0.0,
    )
    DetectionSet(camera_id="cam0", seq=0, capture_ns=0, image_width=1, image_height=1, detector="d")
