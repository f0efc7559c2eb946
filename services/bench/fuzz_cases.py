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
from collections.abc import Callable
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
    st.sampled_from([float("nan"), float("inf"), float("-inf")]),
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
_OTHER_CAMERAS = _CAMERA_IDS.filter(lambda camera: camera != CAMERA)
# Strategies are built once, here: one built inside a draw is analysed anew by hypothesis at every
# case, which costs more than the case. Choices among a case's own values are index draws.
_INDEX = st.integers(0, 2**16 - 1)
_SEQ = st.integers(0, 2**40)
_FEW = st.integers(0, 4)
_HUGE = st.integers(2000, 20000)
_BOOL = st.booleans()
_TRACK_STATES = st.sampled_from(["tentative", "confirmed", "lost"])
_FRAME_IDS = st.sampled_from(["world", "camera", "image"])
_SERVICE_NAMES = st.from_regex(r"\A[a-z][a-z0-9-]{0,12}\Z")
_BYTES = st.binary(max_size=2048)
_DEPTHS = st.integers(1, 100_000)
_AHEAD_NS = st.integers(_SKEW_NS + 500_000_000, 2**62)  # beyond the skew by 0.5 s at least
_SIDES = st.integers(1, 65535)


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


def _pick(draw: st.DrawFn, items: list[Any]) -> Any:
    return items[draw(_INDEX) % len(items)]


def _mutated(draw: st.DrawFn, document: JsonValue) -> JsonValue:
    """The document with one value somewhere replaced by a hostile one."""
    paths = _paths(document)
    if not paths:
        return document
    return _replaced(document, _pick(draw, paths), draw(_HOSTILE_VALUES))


def _truncated(draw: st.DrawFn, payload: bytes) -> bytes:
    """The payload cut short (never empty-handed: a cut anywhere before its end)."""
    return payload[: draw(_INDEX) * len(payload) // 2**16]


def _deep(depth: int) -> bytes:
    return b"[" * depth + b"]" * depth


def json_samples(
    topic: keys.Topic, documents: st.SearchStrategy[JsonValue], byte_limit: int
) -> Sample:
    """Hostile and valid samples of one JSON topic; ``documents`` draws valid messages as
    JSON-ready dicts of camera CAMERA."""
    key = keys.data_key(CAMERA, topic)
    oversize = b" " * (byte_limit + 1)

    def huge_array(draw: st.DrawFn, document: JsonValue) -> bytes:
        lists = [p for p in _paths(document) if isinstance(_at(document, p), list)]
        if not lists:
            return _dumps(document)
        path = _pick(draw, lists)
        items = _at(document, path) or [0]
        return _dumps(_replaced(document, path, items[:1] * draw(_HUGE)))

    def newer_schema(draw: st.DrawFn, document: JsonValue) -> bytes:
        return _dumps(dict(document, schema=document["schema"][:-1] + "9"))

    def future(draw: st.DrawFn, document: JsonValue) -> bytes:
        return _dumps(dict(document, capture_ns=document["capture_ns"] + draw(_AHEAD_NS)))

    variants: list[Callable[[st.DrawFn, JsonValue], bytes]] = [
        lambda draw, _: draw(_BYTES),
        lambda draw, document: _truncated(draw, _dumps(document)),
        lambda draw, document: _dumps(_mutated(draw, document)),
        lambda draw, _: _deep(draw(_DEPTHS)),
        huge_array,
        newer_schema,
        future,
        lambda draw, _: oversize,
        lambda draw, document: _dumps(document),
    ]

    @st.composite
    def one(draw: st.DrawFn) -> InboundSample:
        document = draw(documents)
        if draw(_INDEX) % (len(variants) + 1) == 0:  # a valid message on another camera's key
            return _sample(keys.data_key(draw(_OTHER_CAMERAS), topic), _dumps(document))
        return _sample(key, _pick(draw, variants)(draw, document))

    return one()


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
        seq=draw(_SEQ),
        capture_ns=time.time_ns(),
        image_width=640,
        image_height=480,
        detector="fuzz",
        detections=[_detection(rng) for _ in range(draw(_FEW) % 4)],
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
            world=_transform(rng) if draw(_BOOL) else None,
            keypoints_used=int(rng.integers(0, KEYPOINTS + 1)),
        )
        for index in range(draw(_FEW))
    ]
    return PoseSet(
        camera_id=CAMERA,
        seq=draw(_SEQ),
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
            state=draw(_TRACK_STATES),
            pose=_transform(rng) if draw(_BOOL) else None,
            age=int(rng.integers(0, 1000)),
            hits=int(rng.integers(0, 1000)),
            time_since_update=int(rng.integers(0, 4)),
        )
        for _ in range(draw(_FEW))
    ]
    return TrackSet(
        camera_id=CAMERA,
        seq=draw(_SEQ),
        capture_ns=time.time_ns(),
        tracker="fuzz",
        frame_id=draw(_FRAME_IDS),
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

    @st.composite
    def one(draw: st.DrawFn) -> InboundSample:
        service, instance = draw(_SERVICE_NAMES), draw(_SERVICE_NAMES)
        document = status_message(service, instance).model_dump(mode="json", by_alias=True)
        key_service = service if draw(_BOOL) else draw(_SERVICE_NAMES)
        key = keys.status_key(key_service, instance)
        payload = _pick(
            draw,
            [
                lambda: _dumps(document),
                lambda: _dumps(_mutated(draw, document)),
                lambda: _truncated(draw, _dumps(document)),
                lambda: draw(_BYTES),
                lambda: _OVERSIZE_STATUS,
            ],
        )()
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
    image = _pixels(draw(_INDEX))
    jpeg = _jpeg(image)
    encoding = "jpeg" if draw(_BOOL) else "bgr8"
    valid = image.tobytes() if encoding == "bgr8" else jpeg
    payload = _pick(
        draw,
        [
            lambda: valid,
            lambda: _truncated(draw, valid),
            lambda: draw(_BYTES),
            lambda: forge_jpeg_size(jpeg, draw(_SIDES), draw(_SIDES)),
            lambda: b"\xff\xd8" + b"\xff\xc0\x00\x02" * 4,
            lambda: image.tobytes() + b"\x00",
            lambda: _OVERSIZE_FRAME,
        ],
    )()
    header = frame_header(CAMERA, encoding)
    attachment = _pick(
        draw,
        [
            lambda: _dumps(header),
            lambda: _dumps(header),
            lambda: _dumps(_mutated(draw, header)),
            lambda: _truncated(draw, _dumps(header)),
            lambda: None,
            lambda: draw(_BYTES),
            lambda: _dumps({**header, "width": 16384, "height": 16384}),
            lambda: _dumps({**header, "schema": "fleetsight.frameheader.v2"}),
            lambda: _dumps({**header, "capture_ns": header["capture_ns"] + 10 * _SKEW_NS}),
            lambda: _OVERSIZE_HEADER,
        ],
    )()
    camera = CAMERA if draw(_BOOL) else draw(_CAMERA_IDS)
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
