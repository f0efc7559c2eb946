"""The e2e harness reads a message's stamps from its head only: the same figures as parsing the
whole message, for every stage topic, and the whole parse where the head cannot give them."""

import json

import pytest

from fleetsight.bench.harness import read_stamps
from fleetsight.common.codec import encode_message
from fleetsight.proto.messages import (
    Detection,
    DetectionSet,
    Pose,
    PoseSet,
    Stage,
    Track,
    TrackSet,
    Transform,
)

T = 1_700_000_000_000_000_000


def _stages(*names: str) -> list[Stage]:
    return [Stage(name=n, start_ns=T + 10 * i, end_ns=T + 10 * i + 5) for i, n in enumerate(names)]


def _messages(names: tuple[str, ...]) -> list[bytes]:
    at = Transform(translation_m=[1.0, 0.5, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])
    detection = Detection(
        class_id=0,
        class_name="robot",
        score=0.9,
        box_xyxy=[1.0, 2.0, 30.0, 40.0],
        keypoints=[[5.0, 6.0, 0.9]] * 22,
        embedding=[0.125] * 64,
    )
    envelope = {"camera_id": "cam0", "seq": 7, "capture_ns": T, "stages": _stages(*names)}
    return [
        encode_message(
            DetectionSet(
                **envelope,
                image_width=640,
                image_height=480,
                detector="keypoint_net",
                detections=[detection] * 5,
            )
        ),
        encode_message(
            PoseSet(
                **envelope,
                solver="pnp_ft",
                poses=[
                    Pose(
                        detection_index=0,
                        class_id=0,
                        class_name="robot",
                        score=0.9,
                        camera=at,
                        world=at,
                    )
                ],
            )
        ),
        encode_message(
            TrackSet(
                **envelope,
                tracker="deepsort",
                frame_id="world",
                tracks=[
                    Track(
                        track_id=3,
                        class_id=0,
                        class_name="robot",
                        state="confirmed",
                        pose=at,
                        age=4,
                        hits=4,
                        time_since_update=0,
                    )
                ],
            )
        ),
    ]


def _whole(payload: bytes) -> tuple[int, int, tuple[tuple[str, int, int], ...]]:
    body = json.loads(payload)
    stages = tuple((s["name"], s["start_ns"], s["end_ns"]) for s in body["stages"])
    return body["seq"], body["capture_ns"], stages


@pytest.mark.parametrize(
    "names", [("camera", "detector", "pose"), ("cam]era", "detector"), ("camera",), ()]
)
def test_the_head_gives_what_the_whole_message_gives(names):
    for payload in _messages(names):
        assert read_stamps(payload) == _whole(payload)
        assert read_stamps(payload)[2] == tuple(
            (s.name, s.start_ns, s.end_ns) for s in _stages(*names)
        )


def test_a_message_laid_out_otherwise_is_parsed_whole():
    stages = [{"name": "camera", "start_ns": T, "end_ns": T + 5}]
    payload = json.dumps({"stages": stages, "tracks": [], "seq": 9, "capture_ns": T}).encode()
    assert read_stamps(payload) == (9, T, (("camera", T, T + 5),))


@pytest.mark.parametrize(
    ("payload", "error"),
    [
        (b"not json", ValueError),
        (b'{"seq": 1, "capture_ns": 2}', KeyError),
        (b'{"seq": 1, "stages": []}', KeyError),
        (b'{"seq": 1, "capture_ns": 2, "stages": [1]}', TypeError),
    ],
)
def test_a_message_without_the_fields_is_refused(payload, error):
    with pytest.raises(error):
        read_stamps(payload)


def test_only_the_head_is_parsed_for_the_services_layout():
    """What follows `stages` in a message the codec wrote is never read: cut it to garbage."""
    for payload in _messages(("camera", "detector")):
        head = payload[: payload.index(b"]", payload.index(b'"stages":[')) + 1]
        assert read_stamps(head + b',"detections": [{{{ not json') == _whole(payload)
