"""Bad input on every input key: rejected with a reason, counted, and the good input that follows
is still processed. Real service processes; this test plays the camera."""

import json
import math
import re
import time

import numpy as np
import pytest

from fleetsight.camera.sources.settings import SyntheticSourceSettings
from fleetsight.camera.sources.synthetic import SyntheticSource
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.codec import encode_message
from fleetsight.common.frames import encode_frame
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet, FrameHeader, PoseSet, ServiceStatus, TrackSet

pytestmark = pytest.mark.timeout(120)


def _json_garbage(message) -> list[tuple[str, bytes]]:
    """(reason it must be counted under, payload): bad variants of a valid JSON message."""
    good = encode_message(message)
    as_dict = json.loads(good)
    wrong_version = dict(as_dict, schema=as_dict["schema"].replace("v1", "v9"))
    return [
        ("not_json", bytes(np.random.default_rng(0).integers(0, 256, 300, dtype=np.uint8))),
        ("not_json", b'{"schema": "truncated'),
        ("wrong_schema", json.dumps(wrong_version).encode()),
        ("non_finite", re.sub(rb'"seq":\d+', b'"seq":NaN', good, count=1)),
        ("invalid_message", json.dumps(dict(as_dict, seq=-4)).encode()),
    ]


@pytest.fixture(scope="module")
def pipeline(module_systems):
    system = module_systems.start(
        supervisor={"services": ["detector", "pose", "tracker", "gateway"]}
    )
    system.wait_for(
        lambda: {"detector", "pose", "tracker", "gateway"} <= set(system.health_pids()),
        60,
        "services up",
    )
    session = open_session(ZenohSettings(connect=[system.router_endpoint]))
    statuses: dict[str, ServiceStatus] = {}
    outputs: dict[str, list[dict]] = {"detections": [], "poses": [], "tracks": []}

    def on_status(sample):
        status = ServiceStatus.model_validate_json(sample.payload.to_bytes())
        statuses[status.service] = status

    def on_output(sample):
        _, topic = keys.parse_data_key(str(sample.key_expr))
        if topic in outputs:  # the tests' own frames arrive here too
            outputs[topic].append(json.loads(sample.payload.to_bytes()))

    subscribers = [
        session.declare_subscriber(keys.ALL_STATUS, on_status),
        session.declare_subscriber("fleetsight/cam0/*", on_output),
    ]
    # A good frame through the whole chain first: every stage subscribed and its worker past its
    # start-up (a process listed in /v1/health may still be loading its model), so the tests'
    # counts below wait for the inputs they send and nothing else.
    # A put before the router has propagated a stage's subscription is lost, so the frame is sent
    # again (same seq, a later stamp: the tracker takes it as resequenced) until tracks come back.
    deadline = time.monotonic() + 90
    while not any(m["seq"] == 0 for m in outputs["tracks"]):
        if time.monotonic() > deadline:
            raise AssertionError(
                f"no tracks for a warm-up frame in 90 s; have {sorted(statuses)}; log:\n"
                + system.log()[-4000:]
            )
        payload, encoding, attachment = _good_frame(seq=0)
        session.put("fleetsight/cam0/frame", payload, encoding=encoding, attachment=attachment)
        _wait_quietly(lambda: any(m["seq"] == 0 for m in outputs["tracks"]), 3.0)
    _wait(lambda: statuses.get("detector") is not None, "the detector's status", 30)
    yield system, session, statuses, outputs
    for subscriber in subscribers:
        subscriber.undeclare()
    session.close()


def _good_frame(seq: int, encoding: str = "bgr8"):
    calibration, robot = CameraCalibration(), SimpleRobotModel()
    image = SyntheticSource(SyntheticSourceSettings(seed=seq), calibration, robot).read().image
    header = FrameHeader(
        camera_id="cam0",
        seq=seq,
        capture_ns=time.time_ns(),
        width=640,
        height=480,
        encoding=encoding,
    )
    return encode_frame(image, header)


def _wait_quietly(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def _wait(predicate, what, timeout_s=20.0, seen=None):
    if not _wait_quietly(predicate, timeout_s):
        raise AssertionError(f"timed out waiting for {what}" + (f"; have {seen()}" if seen else ""))


def _rejections(statuses, service):
    status = statuses.get(service)
    return dict(status.rejected_by_reason) if status else {}


def test_detector_rejects_bad_frames_and_keeps_going(pipeline):
    _, session, statuses, outputs = pipeline
    payload, encoding, attachment = _good_frame(seq=1)
    header = json.loads(attachment)
    bad = [
        (b"random bytes", None, "undecodable_frame"),
        (payload, b"\x00\x01 not json", "not_json"),
        (
            payload,
            json.dumps(dict(header, schema="fleetsight.frameheader.v2")).encode(),
            "wrong_schema",
        ),
        (payload, attachment.replace(b'"capture_ns":', b'"capture_ns":NaN,"x":', 1), "non_finite"),
        (payload[:1000], attachment, "undecodable_frame"),
        (
            b"\xff\xd8garbage",
            json.dumps(dict(header, encoding="jpeg")).encode(),
            "undecodable_frame",
        ),
    ]
    expected: dict[str, int] = {}
    for bad_payload, bad_attachment, reason in bad:
        session.put("fleetsight/cam0/frame", bad_payload, attachment=bad_attachment)
        expected[reason] = expected.get(reason, 0) + 1
        # One at a time: the detector decodes in its newest-only worker, so a frame that arrives
        # while the worker is busy replaces the waiting one (counted as dropped, by design).
        _wait(
            lambda: _rejections(statuses, "detector") == expected,
            f"detector rejection counts {expected}",
            seen=lambda: (_rejections(statuses, "detector"), statuses.get("detector")),
        )
    session.put("fleetsight/cam0/frame", payload, encoding=encoding, attachment=attachment)
    _wait(lambda: any(m["seq"] == 1 for m in outputs["tracks"]), "tracks for the good frame")
    assert len(next(m for m in outputs["detections"] if m["seq"] == 1)["detections"]) == 5
    jpeg_payload, jpeg_encoding, jpeg_attachment = _good_frame(seq=2, encoding="jpeg")
    assert jpeg_encoding == "image/jpeg"
    session.put(
        "fleetsight/cam0/frame", jpeg_payload, encoding=jpeg_encoding, attachment=jpeg_attachment
    )
    _wait(lambda: any(m["seq"] == 2 for m in outputs["detections"]), "detections for a JPEG frame")
    assert len(next(m for m in outputs["detections"] if m["seq"] == 2)["detections"]) == 5
    assert statuses["detector"].errors == 0


@pytest.mark.parametrize(
    "service, topic, good_type",
    [
        ("pose", "detections", DetectionSet),
        ("tracker", "poses", PoseSet),
        ("gateway", "tracks", TrackSet),
    ],
)
def test_json_stages_reject_bad_messages_and_keep_going(pipeline, service, topic, good_type):
    _, session, statuses, outputs = pipeline
    seq = 100 + len(topic)
    good = _real_message(session, outputs, topic, seq)
    expected = _rejections(statuses, service)
    for reason, payload in _json_garbage(good):
        session.put(f"fleetsight/cam0/{topic}", payload)
        expected[reason] = expected.get(reason, 0) + 1
        time.sleep(0.15)
    _wait(lambda: _rejections(statuses, service) == expected, f"{service} rejection counts")
    assert statuses[service].errors == 0
    later = good.model_copy(update={"seq": seq + 1, "capture_ns": time.time_ns()})
    session.put(f"fleetsight/cam0/{topic}", encode_message(later))
    downstream = {"detections": "poses", "poses": "tracks", "tracks": None}[topic]
    if downstream:
        _wait(lambda: any(m["seq"] == seq + 1 for m in outputs[downstream]), f"{service} output")
    else:
        _wait(lambda: statuses["gateway"].processed > 0, "gateway processing")


def _real_message(session, outputs, topic, seq):
    """A message the real pipeline produced for a good frame of ours."""
    payload, encoding, attachment = _good_frame(seq)
    session.put("fleetsight/cam0/frame", payload, encoding=encoding, attachment=attachment)
    _wait(lambda: any(m["seq"] == seq for m in outputs[topic]), f"{topic} for frame {seq}")
    message = next(m for m in outputs[topic] if m["seq"] == seq)
    model = {"detections": DetectionSet, "poses": PoseSet, "tracks": TrackSet}[topic]
    return model.model_validate(message)


def test_unknown_camera_is_rejected_by_pose(pipeline):
    _, session, statuses, _ = pipeline
    before = _rejections(statuses, "pose").get("unknown_camera", 0)
    message = DetectionSet(
        camera_id="nocal",
        seq=1,
        capture_ns=time.time_ns(),
        image_width=640,
        image_height=480,
        detector="test",
    )
    session.put("fleetsight/nocal/detections", encode_message(message))
    _wait(
        lambda: _rejections(statuses, "pose").get("unknown_camera", 0) == before + 1,
        "unknown_camera",
    )


def test_tracker_refuses_stale_frames(pipeline):
    _, session, statuses, _ = pipeline
    now = time.time_ns()
    first = PoseSet(camera_id="cam9", seq=5, capture_ns=now, solver="test")
    stale = PoseSet(camera_id="cam9", seq=4, capture_ns=now - 10**9, solver="test")
    for message in (first, first, stale):
        session.put("fleetsight/cam9/poses", encode_message(message))
        time.sleep(0.15)
    _wait(
        lambda: {"duplicate", "out_of_order"} <= set(_rejections(statuses, "tracker")),
        "order checks",
    )
    assert statuses["tracker"].errors == 0 and not math.isnan(statuses["tracker"].fps)
