import json

import jsonschema

from fleetsight.common.codec import encode_message
from fleetsight.proto.messages import FrameHeader, TrackSet
from fleetsight.proto.schema_export import SCHEMA_DIR, schema_documents, stale_schemas


def test_committed_schemas_are_current():
    stale = stale_schemas()
    assert not stale, f"run `fleetsight schema` and commit proto/schema/: stale {stale}"


def test_stale_detection_notices_a_change(tmp_path):
    for name, text in schema_documents().items():
        (tmp_path / name).write_text(text)
    assert stale_schemas(tmp_path) == []
    (tmp_path / "TrackSet.json").write_text("{}")
    assert stale_schemas(tmp_path) == ["TrackSet.json"]


def test_messages_validate_against_their_schema():
    schema = json.loads((SCHEMA_DIR / "TrackSet.json").read_text())
    message = json.loads(
        encode_message(
            TrackSet(camera_id="cam0", seq=1, capture_ns=2, tracker="t", frame_id="world")
        )
    )
    jsonschema.validate(message, schema)
    message["schema"] = "fleetsight.trackset.v2"
    try:
        jsonschema.validate(message, schema)
    except jsonschema.ValidationError:
        pass
    else:
        raise AssertionError("schema accepted a wrong version")


def test_header_schema_lists_encodings():
    schema = json.loads((SCHEMA_DIR / "FrameHeader.json").read_text())
    assert set(schema["properties"]["encoding"]["enum"]) == {"bgr8", "jpeg"}
    FrameHeader.model_validate(
        json.loads(
            json.dumps(
                {
                    "schema": "fleetsight.frameheader.v1",
                    "camera_id": "c",
                    "seq": 0,
                    "capture_ns": 0,
                    "width": 2,
                    "height": 2,
                    "encoding": "jpeg",
                }
            )
        )
    )
