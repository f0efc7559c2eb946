"""Hypothesis strategies for hostile input on every key a service subscribes to.

Each strategy draws one InboundSample as the Zenoh callback would hand it to a handler: random
bytes, a valid message cut short, a valid message with one value replaced (wrong types, huge or
negative numbers, NaN and infinity, long strings), deep JSON, huge arrays, a newer schema
version, a capture stamp in the future, a key naming another camera, a payload over the key's
byte limit, and (so the good path is exercised too) valid messages. Frames add truncated and
size-forged JPEGs, raw pixels of the wrong length and forged or missing FrameHeaders.
"""

from __future__ import annotations

import json
import time
from typing import Any

import cv2
import numpy as np
from hypothesis import strategies as st

from fleetsight.common.codec import encode_message
from fleetsight.common.runtime import InboundSample
from fleetsight.common.settings import IngressSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import (
    Detection,
    DetectionSet,
    FrameHeader,
    Pose,
    PoseSet,
    ServiceStatus,
    Track,
    TrackSet,
    Transform,
)

CAMERA = "cam0"
"""The camera every valid case is for (the pose service has its calibration)."""
FRAME_SIZE = (96, 64)
"""Width, height of the valid frames: small, so a case costs milliseconds."""
CLASS_NAMES = ("mecanum_arm", "mecanum_standard", "omni_3wheel", "robot")
KEYPOINTS = 22

JsonValue = Any
Sample = st.SearchStrategy[InboundSample]

_LIMITS = IngressSettings()
_SKEW_NS = int(_LIMITS.max_future_skew_s * 1e9)

# Values a hostile publisher might put anywhere in a message.
_HOSTILE_VALUES: st.SearchStrategy[JsonValue] = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=80),
    st.just("x" * 100_000),
    st.lists(st.integers(), max_size=20),
    st.just([0.0] * 50_000),
    st.dictionaries(st.text(max_size=8), st.integers(), max_size=5),
)
_CAMERA_IDS = st.one_of(
    st.just(CAMERA),
    st.just("cam1"),
    st.from_regex(r"\A[A-Za-z0-9][A-Za-z0-9_.-]{0,20}\Z"),
)


def _sample(key: str, payload: bytes, attachment: bytes | None = None) -> InboundSample:
    return InboundSample(
        key=key,
        payload=payload,
        encoding="application/json",
        attachment=attachment,
        received_ns=time.time_ns(),
    )


def _dumps(value: JsonValue) -> bytes:
    # allow_nan: NaN and Infinity written as JSON5-style literals, as a hostile sender might.
    return json.dumps(value, allow_nan=True).encode()


def _paths(value: JsonValue, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside a JSON document (the root excluded)."""
    found: list[tuple[Any, ...]] = []
    items: list[tuple[Any, JsonValue]] = []
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = list(enumerate(value))
    for name, inner in items[:64]:
        found.append((*prefix, name))
        found.extend(_paths(inner, (*prefix, name)))
    return found


def _replaced(document: JsonValue, path: tuple[Any, ...], value: JsonValue) -> JsonValue:
    copy = json.loads(json.dumps(document))
    target = copy
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    return copy


@st.composite
def _mutated(draw: st.DrawFn, documents: st.SearchStrategy[JsonValue]) -> JsonValue:
    """A valid document with one value somewhere replaced by a hostile one."""
    document = draw(documents)
    paths = _paths(document)
    if not paths:
        return document
    return _replaced(document, draw(st.sampled_from(paths)), draw(_HOSTILE_VALUES))


@st.composite
def _truncated(draw: st.DrawFn, payloads: st.SearchStrategy[bytes]) -> bytes:
    payload = draw(payloads)
    return payload[: draw(st.integers(0, max(len(payload) - 1, 0)))]


def _deep(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def json_samples(
    topic: keys.Topic, documents: st.SearchStrategy[JsonValue], byte_limit: int
) -> Sample:
    """Hostile and valid samples of one JSON topic; ``documents`` draws valid messages as
    JSON-ready dicts of camera CAMERA."""
    key = keys.data_key(CAMERA, topic)

    @st.composite
    def on_key(draw: st.DrawFn, payloads: st.SearchStrategy[bytes]) -> InboundSample:
        return _sample(key, draw(payloads))

    valid = documents.map(_dumps)
    stamped = st.builds(
        lambda document, ahead_ns: _dumps(
            dict(document, capture_ns=document["capture_ns"] + ahead_ns)
        ),
        documents,
        # Beyond the skew by half a second at least: the case is handled a little later.
        st.integers(_SKEW_NS + 500_000_000, 2**62),
    )

    @st.composite
    def mismatched(draw: st.DrawFn) -> InboundSample:
        camera = draw(_CAMERA_IDS.filter(lambda c: c != CAMERA))
        return _sample(keys.data_key(camera, topic), draw(valid))

    @st.composite
    def huge_array(draw: st.DrawFn) -> bytes:
        document = draw(documents)
        lists = [p for p in _paths(document) if isinstance(_at(document, p), list)]
        if not lists:
            return _dumps(document)
        path = draw(st.sampled_from(lists))
        items = _at(document, path) or [0]
        return _dumps(_replaced(document, path, items[:1] * draw(st.integers(2000, 20000))))

    return st.one_of(
        on_key(st.binary(max_size=2048)),
        on_key(_truncated(valid)),
        on_key(_mutated(documents).map(_dumps)),
        on_key(st.integers(1, 100_000).map(_deep)),
        on_key(huge_array()),
        on_key(documents.map(lambda d: _dumps(dict(d, schema=d["schema"][:-1] + "9")))),
        on_key(stamped),
        mismatched(),
        on_key(st.just(b" " * (byte_limit + 1))),
        on_key(valid),
    )


def _at(document: JsonValue, path: tuple[Any, ...]) -> JsonValue:
    for part in path:
        document = document[part]
    return document


# -- valid messages ----------------------------------------------------------------------------

# Valid content comes from a generator seeded by hypothesis: drawing each of a detection's ~130
# floats through hypothesis would cost tens of milliseconds a case.
_rngs = st.integers(0, 2**32 - 1).map(np.random.default_rng)


def _detection(rng: np.random.Generator) -> Detection:
    x1, y1 = rng.uniform(0, 600), rng.uniform(0, 440)
    count = int(rng.choice([0, 4, KEYPOINTS]))
    keypoints = np.column_stack(
        [rng.uniform(-50, 700, count), rng.uniform(-50, 500, count), rng.uniform(0, 1, count)]
    )
    embedding = rng.normal(size=64)
    return Detection(
        class_id=int(rng.integers(0, 6)),
        class_name=str(rng.choice(CLASS_NAMES)),
        score=float(rng.uniform()),
        box_xyxy=[x1, y1, x1 + rng.uniform(0, 200), y1 + rng.uniform(0, 200)],
        keypoints=keypoints.tolist(),
        embedding=(embedding / np.linalg.norm(embedding)).tolist() if rng.uniform() < 0.5 else None,
    )


def _transform(rng: np.random.Generator) -> Transform:
    q = rng.normal(size=4)
    return Transform(
        translation_m=rng.uniform(-1e3, 1e3, 3).tolist(),
        rotation_xyzw=(q / np.linalg.norm(q)).tolist(),
    )


@st.composite
def detection_sets(draw: st.DrawFn) -> JsonValue:
    rng = draw(_rngs)
    return DetectionSet(
        camera_id=CAMERA,
        seq=draw(st.integers(0, 2**40)),
        capture_ns=time.time_ns(),
        image_width=640,
        image_height=480,
        detector="fuzz",
        detections=[_detection(rng) for _ in range(draw(st.integers(0, 3)))],
    ).model_dump(mode="json", by_alias=True)


@st.composite
def pose_sets(draw: st.DrawFn) -> JsonValue:
    rng = draw(_rngs)
    poses = [
        Pose(
            detection_index=index,
            class_id=int(rng.integers(0, 6)),
            class_name=str(rng.choice(CLASS_NAMES)),
            score=float(rng.uniform()),
            camera=_transform(rng),
            world=_transform(rng) if draw(st.booleans()) else None,
            keypoints_used=int(rng.integers(0, KEYPOINTS + 1)),
        )
        for index in range(draw(st.integers(0, 4)))
    ]
    return PoseSet(
        camera_id=CAMERA,
        seq=draw(st.integers(0, 2**40)),
        capture_ns=time.time_ns(),
        solver="fuzz",
        poses=poses,
    ).model_dump(mode="json", by_alias=True)


@st.composite
def track_sets(draw: st.DrawFn) -> JsonValue:
    rng = draw(_rngs)
    tracks = [
        Track(
            track_id=int(rng.integers(0, 2**31)),
            class_id=int(rng.integers(0, 6)),
            class_name=str(rng.choice(CLASS_NAMES)),
            state=draw(st.sampled_from(["tentative", "confirmed", "lost"])),
            pose=_transform(rng) if draw(st.booleans()) else None,
            age=int(rng.integers(0, 1000)),
            hits=int(rng.integers(0, 1000)),
            time_since_update=int(rng.integers(0, 4)),
        )
        for _ in range(draw(st.integers(0, 4)))
    ]
    return TrackSet(
        camera_id=CAMERA,
        seq=draw(st.integers(0, 2**40)),
        capture_ns=time.time_ns(),
        tracker="fuzz",
        frame_id=draw(st.sampled_from(["world", "camera", "image"])),
        tracks=tracks,
    ).model_dump(mode="json", by_alias=True)


def status_message(service: str, instance: str) -> ServiceStatus:
    now = time.time_ns()
    return ServiceStatus(
        camera_id="*",
        seq=1,
        capture_ns=now,
        service=service,
        instance=instance,
        pid=1,
        host="fuzz",
        started_ns=now,
        fps=1.0,
    )


_OVERSIZE_STATUS = b" " * (_LIMITS.max_bytes.status + 1)


def status_samples() -> Sample:
    """Statuses on ``fleetsight/@status/<service>/<instance>``, some naming another instance."""
    names = st.from_regex(r"\A[a-z][a-z0-9-]{0,12}\Z")

    @st.composite
    def one(draw: st.DrawFn) -> InboundSample:
        service, instance = draw(names), draw(names)
        document = status_message(service, instance).model_dump(mode="json", by_alias=True)
        key_service = draw(st.just(service) | names)
        key = keys.status_key(key_service, instance)
        payload = draw(
            st.one_of(
                st.just(_dumps(document)),
                _mutated(st.just(document)).map(_dumps),
                _truncated(st.just(_dumps(document))),
                st.binary(max_size=512),
                st.just(_OVERSIZE_STATUS),
            )
        )
        return _sample(key, payload)

    return one()


# -- frames ------------------------------------------------------------------------------------


def _pixels(seed: int) -> np.ndarray:
    width, height = FRAME_SIZE
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def _jpeg(image: np.ndarray) -> bytes:
    ok, buffer = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])
    if not ok:
        raise RuntimeError("cv2 cannot encode a JPEG")
    return bytes(buffer.tobytes())


def forge_jpeg_size(jpeg: bytes, width: int, height: int) -> bytes:
    """The JPEG with the size in its first SOF segment replaced (its data left as it was)."""
    data = bytearray(jpeg)
    position = 2
    while position + 9 < len(data):
        marker, length = (
            data[position + 1],
            int.from_bytes(data[position + 2 : position + 4], "big"),
        )
        if marker in (0xC0, 0xC1, 0xC2):
            data[position + 5 : position + 7] = height.to_bytes(2, "big")
            data[position + 7 : position + 9] = width.to_bytes(2, "big")
            return bytes(data)
        position += 2 + length
    raise ValueError("no SOF segment")


def frame_header(camera: str, encoding: str, **update: Any) -> JsonValue:
    width, height = FRAME_SIZE
    header = FrameHeader(
        camera_id=camera,
        seq=1,
        capture_ns=time.time_ns(),
        width=width,
        height=height,
        encoding="jpeg" if encoding == "jpeg" else "bgr8",
    ).model_dump(mode="json", by_alias=True)
    return {**header, **update}


_OVERSIZE_FRAME = b"\x00" * (_LIMITS.max_bytes.frame + 1)
_OVERSIZE_HEADER = b" " * (_LIMITS.max_bytes.frame_header + 1)


@st.composite
def frame_samples(draw: st.DrawFn) -> InboundSample:
    """A frame sample: valid or forged pixels under a valid, forged or missing header."""
    image = _pixels(draw(st.integers(0, 2**16)))
    jpeg = _jpeg(image)
    encoding = draw(st.sampled_from(["bgr8", "jpeg"]))
    valid = image.tobytes() if encoding == "bgr8" else jpeg
    payload = draw(
        st.one_of(
            st.just(valid),
            _truncated(st.just(valid)),
            st.binary(max_size=4096),
            st.builds(forge_jpeg_size, st.just(jpeg), st.integers(1, 65535), st.integers(1, 65535)),
            st.just(b"\xff\xd8" + b"\xff\xc0\x00\x02" * 4),
            st.just(image.tobytes() + b"\x00"),
            st.just(_OVERSIZE_FRAME),
        )
    )
    header = frame_header(CAMERA, encoding)
    big = {"width": 16384, "height": 16384}
    attachment = draw(
        st.one_of(
            st.just(_dumps(header)),
            st.just(_dumps(header)),
            _mutated(st.just(header)).map(_dumps),
            _truncated(st.just(_dumps(header))),
            st.just(None),
            st.binary(max_size=256),
            st.just(_dumps({**header, **big})),
            st.just(_dumps({**header, "schema": "fleetsight.frameheader.v2"})),
            st.just(_dumps({**header, "capture_ns": header["capture_ns"] + 10 * _SKEW_NS})),
            st.just(_OVERSIZE_HEADER),
        )
    )
    camera = draw(st.just(CAMERA) | _CAMERA_IDS)
    return InboundSample(
        key=keys.data_key(camera, "frame"),
        payload=payload,
        encoding="image/jpeg" if encoding == "jpeg" else "application/octet-stream;bgr8",
        attachment=attachment,
        received_ns=time.time_ns(),
    )


def good_frame() -> InboundSample:
    """One valid bgr8 frame of CAMERA, captured now."""
    return InboundSample(
        key=keys.data_key(CAMERA, "frame"),
        payload=_pixels(0).tobytes(),
        encoding="application/octet-stream;bgr8",
        attachment=_dumps(frame_header(CAMERA, "bgr8")),
        received_ns=time.time_ns(),
    )


def good_json(topic: keys.Topic) -> InboundSample:
    """One valid, empty message of CAMERA on ``topic`` (detections, poses or tracks), captured
    now."""
    common = {"camera_id": CAMERA, "seq": 1, "capture_ns": time.time_ns()}
    message: DetectionSet | PoseSet | TrackSet
    if topic == "detections":
        message = DetectionSet(**common, image_width=640, image_height=480, detector="good")
    elif topic == "poses":
        message = PoseSet(**common, solver="good")
    else:
        message = TrackSet(**common, tracker="good", frame_id="world")
    return _sample(keys.data_key(CAMERA, topic), encode_message(message))


def good_status() -> InboundSample:
    message = status_message("fuzz", "good")
    return _sample(keys.status_key("fuzz", "good"), encode_message(message))
