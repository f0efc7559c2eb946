"""The SDK's models against the wire contract's JSON Schemas (proto/schema/): the same field
names, the same JSON types, the same required fields, for every message and nested model; and
real messages (built by the server's own models) read back unchanged.

The SDK's documented differences (fleetsight_client/models.py) are named here, not skipped over:
extra fields are allowed, and each convention-renamed key is one required field with two
spellings."""

import json
import math
import time

import fleetsight_client.models as sdk
import jsonschema
import pytest
from support import REPO

from fleetsight.gateway.conventions import Convention as ServerConvention
from fleetsight.proto import messages as proto

SCHEMA_DIR = REPO / "proto" / "schema"
# proto's key -> the key the gateway uses instead in another convention (gateway/conventions.py).
RENAMED = {
    "translation_m": "translation_mm",
    "rotation_xyzw": "rotation_wxyz",
    "linear_mps": "linear_mmps",
}
# Fields the SDK reads that the proto schema does not define: the gateway adds them.
GATEWAY_ADDED = {"convention"}
MODELS = {
    "TrackSet": sdk.TrackSet,
    "PoseSet": sdk.PoseSet,
    "ServiceStatus": sdk.ServiceStatus,
}
NESTED = {
    "Track": sdk.Track,
    "Transform": sdk.Transform,
    "Velocity": sdk.Velocity,
    "Stage": sdk.Stage,
    "Pose": sdk.Pose,
    "PoseFailure": sdk.PoseFailure,
}


def _resolve(schema: dict, defs: dict) -> dict:
    if "$ref" in schema:
        return defs[schema["$ref"].rsplit("/", 1)[1]]
    return schema


def json_type(schema: dict, defs: dict) -> frozenset:
    """The JSON types a property admits, nested: 'integer', 'array[number]', 'object:Track'..."""
    if "$ref" in schema:
        return frozenset({f"object:{schema['$ref'].rsplit('/', 1)[1]}"})
    if "anyOf" in schema:
        return frozenset().union(*(json_type(s, defs) for s in schema["anyOf"]))
    kind = schema.get("type")
    if kind is None and "const" in schema:
        kind = type(schema["const"]).__name__.replace("str", "string")
    if kind is None and "enum" in schema:
        kind = "string"
    if kind == "array":
        return frozenset(
            f"array[{'|'.join(sorted(json_type(schema['items'], defs)))}]" for _ in [0]
        )
    if (
        kind == "object"
        and "additionalProperties" in schema
        and isinstance(schema["additionalProperties"], dict)
    ):
        inner = "|".join(sorted(json_type(schema["additionalProperties"], defs)))
        return frozenset({f"map[{inner}]"})
    return frozenset({kind})


def proto_schema(name: str) -> tuple[dict, dict]:
    """(the schema of ``name``, the $defs it refers to), from proto/schema/."""
    for file in SCHEMA_DIR.glob("*.json"):
        document = json.loads(file.read_text())
        defs = document.get("$defs", {})
        if file.stem == name:
            return document, defs
        if name in defs:
            return defs[name], defs
    raise KeyError(name)


def sdk_schema(model) -> tuple[dict, dict]:
    document = model.model_json_schema(by_alias=True)
    return document, document.get("$defs", {})


def _required(schema: dict) -> set:
    return set(schema.get("required", []))


@pytest.mark.parametrize("name", [*MODELS, *NESTED])
def test_sdk_model_matches_the_schema(name):
    model = {**MODELS, **NESTED}[name]
    wire, wire_defs = proto_schema(name)
    ours, our_defs = sdk_schema(model)
    wire_props, our_props = wire["properties"], ours["properties"]
    renamed = {RENAMED[k] for k in wire_props if k in RENAMED}
    assert set(our_props) - renamed - GATEWAY_ADDED == set(wire_props), name
    for field, schema in wire_props.items():
        ours_type = json_type(our_props[field], our_defs)
        wire_type = json_type(schema, wire_defs)
        if field in RENAMED:
            # Optional in the SDK only because its other spelling may stand in for it.
            assert ours_type - {"null"} == wire_type, (name, field)
            assert json_type(our_props[RENAMED[field]], our_defs) == ours_type
        else:
            assert ours_type == wire_type, (name, field, ours_type, wire_type)
    assert _required(ours) == _required(wire) - set(RENAMED), name
    # What the SDK lets through that the schema does not: extra fields only (forward compatible).
    assert wire.get("additionalProperties") is False
    assert ours.get("additionalProperties", True) is not False


def _messages():
    transform = proto.Transform(translation_m=[1.0, 2.0, 0.1], rotation_xyzw=[0, 0, 0.6, 0.8])
    track = proto.Track(
        track_id=4,
        class_id=1,
        class_name="drone",
        state="confirmed",
        pose=transform,
        velocity=proto.Velocity(linear_mps=[0.1, 0, 0], angular_radps=[0, 0, 0.2]),
        covariance=[[float(i == j) for j in range(8)] for i in range(8)],
        box_xyxy=[1, 2, 3, 4],
        age=3,
        hits=3,
        time_since_update=0,
    )
    now = time.time_ns()
    stage = proto.Stage(name="tracker", start_ns=now - 5, end_ns=now)
    pose = proto.Pose(
        detection_index=0,
        class_id=1,
        class_name="drone",
        score=0.5,
        camera=transform,
        world=transform,
        reprojection_error_px=0.3,
        keypoints_used=5,
        covariance=[[float(i == j) for j in range(6)] for i in range(6)],
        flags=["ambiguous"],
    )
    return {
        "TrackSet": proto.TrackSet(
            camera_id="cam0",
            seq=7,
            capture_ns=now,
            tracker="t",
            frame_id="world",
            tracks=[track],
            stages=[stage],
        ),
        "PoseSet": proto.PoseSet(
            camera_id="cam0",
            seq=7,
            capture_ns=now,
            solver="s",
            poses=[pose],
            failures=[proto.PoseFailure(detection_index=1, reason="few_keypoints")],
        ),
        "ServiceStatus": proto.ServiceStatus(
            camera_id="*",
            seq=1,
            capture_ns=now,
            service="pose",
            instance="a",
            pid=3,
            host="h",
            started_ns=now,
            fps=9.5,
            rejected_by_reason={"not_json": 2},
            rejected=2,
            last_age_ms=12.0,
        ),
    }


@pytest.mark.parametrize("name", list(MODELS))
def test_real_messages_read_back_unchanged(name):
    message = _messages()[name]
    wire = json.loads(message.model_dump_json(by_alias=True))
    schema, _ = proto_schema(name)
    jsonschema.validate(wire, schema)
    read = MODELS[name].model_validate(wire)
    assert json.loads(read.model_dump_json(by_alias=True, exclude_unset=True)) == wire


@pytest.mark.parametrize(
    "convention",
    [ServerConvention("ned", "wxyz", "mm"), ServerConvention("unity", "xyzw", "mm")],
)
def test_converted_sets_read_in_every_spelling(convention):
    """The gateway's own converter makes the message; the SDK reads it and its properties give
    the same robot back in metres and (x, y, z, w)."""
    wire = json.loads(_messages()["TrackSet"].model_dump_json(by_alias=True))
    converted = convention.apply(wire)
    read = sdk.TrackSet.model_validate(converted)
    assert read.convention is not None and read.convention.units == "mm"
    pose = read.tracks[0].pose
    native = ServerConvention(convention.frame, "xyzw", "m").apply(wire)["tracks"][0]["pose"]
    assert pose.translation_metres == pytest.approx(native["translation_m"])
    assert pose.quaternion_xyzw == pytest.approx(native["rotation_xyzw"])
    assert math.isclose(sum(v * v for v in pose.rotation), 1.0, rel_tol=1e-9)
    assert read.tracks[0].velocity.linear_mmps is not None


def test_a_transform_needs_exactly_one_spelling():
    with pytest.raises(ValueError, match="exactly one of translation_m or translation_mm"):
        sdk.Transform.model_validate({"rotation_xyzw": [0, 0, 0, 1]})
    with pytest.raises(ValueError, match="exactly one of rotation_xyzw or rotation_wxyz"):
        sdk.Transform.model_validate(
            {
                "translation_m": [0, 0, 0],
                "rotation_xyzw": [0, 0, 0, 1],
                "rotation_wxyz": [1, 0, 0, 0],
            }
        )


def test_a_newer_gateways_extra_fields_are_kept():
    """e.g. `age_ms` on every stream message (issue 17): read, not refused."""
    wire = json.loads(_messages()["TrackSet"].model_dump_json(by_alias=True))
    message = sdk.TracksMessage.model_validate(
        {
            "type": "tracks",
            "dropped": 0,
            "dropped_total": 2,
            "age_ms": 4.5,
            "quality": "ok",
            "data": dict(wire, something_new=1),
        }
    )
    assert message.age_ms == 4.5 and message.model_extra == {"quality": "ok"}
    assert message.data.model_extra == {"something_new": 1}


def test_partial_items_have_the_wire_items_fields_all_optional():
    """A fields= stream's items: the same keys as Track / Pose (and exactly the ones the gateway
    lets a client select), every one optional."""
    from fleetsight_client import PartialPose, PartialTrack
    from fleetsight_client.models import Pose as SdkPose
    from fleetsight_client.models import Track as SdkTrack

    from fleetsight.gateway.params import ITEM_FIELDS

    for partial, whole, kind in (
        (PartialTrack, SdkTrack, "tracks"),
        (PartialPose, SdkPose, "poses"),
    ):
        assert set(partial.model_fields) == set(whole.model_fields) == ITEM_FIELDS[kind]
        assert all(not f.is_required() for f in partial.model_fields.values())
        assert partial.model_validate({}).model_dump(exclude_none=True) == {}
    track = PartialTrack.model_validate(
        {"track_id": 4, "pose": {"translation_mm": [1.0, 2.0, 3.0], "rotation_xyzw": [0, 0, 0, 1]}}
    )
    assert track.track_id == 4 and track.pose.translation_metres == [0.001, 0.002, 0.003]
    assert track.state is None
