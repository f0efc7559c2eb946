"""The ingress bounds (common/ingress.py): sizes before decoding, JPEG sizes from the header, key
and payload agreeing on the camera, future stamps, and bounded per-camera state."""

import json
import threading
import time

import cv2
import numpy as np
import pytest
from support import loopback_zenoh

from fleetsight.common import frames
from fleetsight.common.codec import encode_message
from fleetsight.common.errors import FrameDecodeError, MessageRejected
from fleetsight.common.frames import decode_pixels, encode_frame
from fleetsight.common.ingress import CameraTable, Ingress
from fleetsight.common.jpeg_header import jpeg_size
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressByteLimits, IngressSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import FrameHeader, PoseSet

pytestmark = pytest.mark.timeout(60)

NOW_NS = 1_800_000_000 * 10**9


def sample(key, payload, attachment=None) -> InboundSample:
    return InboundSample(key, payload, "application/json", attachment, time.time_ns())


def poses(camera="cam0", capture_ns=NOW_NS, seq=1) -> bytes:
    return encode_message(PoseSet(camera_id=camera, seq=seq, capture_ns=capture_ns, solver="t"))


def image(width=64, height=48) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (height, width, 3), dtype=np.uint8)


def header(width=64, height=48, encoding="jpeg", camera="cam0", capture_ns=NOW_NS):
    return FrameHeader(
        camera_id=camera,
        seq=1,
        capture_ns=capture_ns,
        width=width,
        height=height,
        encoding=encoding,
    )


def forged(jpeg: bytes, width: int, height: int) -> bytes:
    """The JPEG with its SOF0 size replaced."""
    at = jpeg.index(b"\xff\xc0")
    return jpeg[: at + 5] + height.to_bytes(2, "big") + width.to_bytes(2, "big") + jpeg[at + 9 :]


def rejection(call) -> str:
    with pytest.raises(MessageRejected) as refused:
        call()
    return refused.value.reason


# -- JPEG header ---------------------------------------------------------------------------------


@pytest.mark.parametrize("progressive", [0, 1])
def test_jpeg_size_is_read_from_the_frame_header(progressive):
    ok, buffer = cv2.imencode(".jpg", image(70, 30), [cv2.IMWRITE_JPEG_PROGRESSIVE, progressive])
    assert ok and jpeg_size(buffer.tobytes()) == (70, 30)


def test_jpeg_size_refuses_what_is_no_jpeg_or_is_cut_short():
    jpeg = cv2.imencode(".jpg", image())[1].tobytes()
    for bad, message in [
        (b"not a jpeg", "does not start with SOI"),
        (jpeg[:20], "no frame header"),
        (b"\xff\xd8\x00\x00\x00\x00", "marker expected"),
        (forged(jpeg, 0, 48), "0x48"),
    ]:
        with pytest.raises(FrameDecodeError, match=message):
            jpeg_size(bad)


def test_a_jpeg_too_big_in_its_own_header_is_refused_without_decoding(monkeypatch):
    jpeg = cv2.imencode(".jpg", image())[1].tobytes()

    def no_decoding(*_):
        raise AssertionError("cv2.imdecode called")

    monkeypatch.setattr(frames.cv2, "imdecode", no_decoding)
    # The FrameHeader says 64x48 (within the limit); the JPEG's own header says 60000x40000.
    assert rejection(lambda: decode_pixels(forged(jpeg, 60000, 40000), header())) == (
        "frame_too_large"
    )
    # Within the limit but another size than the FrameHeader's: refused before decoding too.
    with pytest.raises(FrameDecodeError, match="JPEG header gives 640x480 pixels, FrameHeader"):
        decode_pixels(forged(jpeg, 640, 480), header(), 7680, 4320)


def test_a_frame_header_beyond_the_limit_is_refused_before_its_pixels():
    ingress = Ingress(IngressSettings(max_image_width=1920, max_image_height=1080), lambda: NOW_NS)
    big = header(3840, 2160, encoding="bgr8")
    frame = sample("fleetsight/cam0/frame", b"", encode_message(big))
    assert rejection(lambda: ingress.frame_header(frame)) == "frame_too_large"
    payload, _, attachment = encode_frame(image(), header(encoding="bgr8"))
    good = ingress.frame_header(sample("fleetsight/cam0/frame", payload, attachment))
    assert (good.width, good.height) == (64, 48)


# -- sizes, keys, stamps -------------------------------------------------------------------------


def test_an_oversize_payload_is_refused_before_decoding():
    ingress = Ingress(IngressSettings(max_bytes=IngressByteLimits(poses=1024)), lambda: NOW_NS)
    # Not JSON at all, and yet refused as too_large: the size is checked first.
    assert (
        rejection(
            lambda: ingress.message(sample(keys.data_key("cam0", "poses"), b"\xff" * 1025), PoseSet)
        )
        == "too_large"
    )
    attachment = b" " * (64 * 1024 + 1)
    frame = sample("fleetsight/cam0/frame", b"", attachment)
    assert rejection(lambda: ingress.frame_header(frame)) == "too_large"
    assert ingress.message(sample(keys.data_key("cam0", "poses"), poses()), PoseSet).seq == 1


def test_key_and_payload_must_agree_on_the_camera():
    ingress = Ingress(IngressSettings(), lambda: NOW_NS)
    assert (
        rejection(lambda: ingress.message(sample("fleetsight/cam1/poses", poses("cam0")), PoseSet))
        == "key_mismatch"
    )
    frame = sample("fleetsight/intruder/frame", b"", encode_message(header()))
    assert rejection(lambda: ingress.frame_header(frame)) == "key_mismatch"
    status = json.dumps(
        {
            "schema": "fleetsight.servicestatus.v1",
            "camera_id": "*",
            "seq": 1,
            "capture_ns": NOW_NS,
            "service": "tracker",
            "instance": "a",
            "pid": 1,
            "host": "h",
            "started_ns": NOW_NS,
            "fps": 1.0,
        }
    ).encode()
    assert ingress.status(sample(keys.status_key("tracker", "a"), status)).instance == "a"
    assert (
        rejection(lambda: ingress.status(sample(keys.status_key("detector", "a"), status)))
        == "key_mismatch"
    )


def test_a_stamp_beyond_the_skew_is_refused_as_future_time():
    ingress = Ingress(IngressSettings(max_future_skew_s=2.0), lambda: NOW_NS)
    key = keys.data_key("cam0", "poses")
    year_ahead = NOW_NS + 365 * 86400 * 10**9
    assert (
        rejection(lambda: ingress.message(sample(key, poses(capture_ns=year_ahead)), PoseSet))
        == "future_time"
    )
    assert (
        rejection(
            lambda: ingress.message(sample(key, poses(capture_ns=NOW_NS + 2_100_000_000)), PoseSet)
        )
        == "future_time"
    )
    assert ingress.message(sample(key, poses(capture_ns=NOW_NS + 1_900_000_000)), PoseSet)
    frame = sample("fleetsight/cam0/frame", b"", encode_message(header(capture_ns=year_ahead)))
    assert rejection(lambda: ingress.frame_header(frame)) == "future_time"


# -- per-camera state ----------------------------------------------------------------------------


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_camera_table_is_bounded_and_forgets_idle_cameras():
    clock, forgotten = FakeClock(), []
    table: CameraTable[str] = CameraTable(2, 10.0, clock, on_evict=forgotten.append)
    table.put("cam0", "a")
    clock.now = 5.0
    table.put("cam1", "b")
    # Full of active cameras: the new one is refused, the others keep their state.
    assert rejection(lambda: table.use("cam2", lambda: "c")) == "too_many_cameras"
    assert table.snapshot() == {"cam0": "a", "cam1": "b"}
    clock.now = 12.0  # cam0 silent for 12 s: evicted, and cam2 fits
    assert table.use("cam2", lambda: "c") == "c"
    assert forgotten == ["cam0"] and set(table) == {"cam1", "cam2"}
    clock.now = 14.0
    table.use("cam1", lambda: "new")  # a use keeps a camera alive (and keeps its entry)
    clock.now = 23.0
    assert table.snapshot() == {"cam1": "b"} and forgotten == ["cam0", "cam2"]
    assert table.evicted == 2


# -- the runtime: the byte limit in the Zenoh callback -------------------------------------------


def test_the_runtime_refuses_an_oversize_sample_before_it_reaches_the_handler():
    with loopback_zenoh(2) as (service_session, test_session):
        limits = IngressSettings(max_bytes=IngressByteLimits(poses=2048))
        runtime = ServiceRuntime(service_session, "probe", "a", ingress=limits)
        handled: list[int] = []
        runtime.subscribe_topic("poses", "*")
        worker = threading.Thread(
            target=runtime.run_worker, args=(lambda s: handled.append(len(s.payload)),)
        )
        worker.start()
        try:
            time.sleep(0.3)
            test_session.put("fleetsight/cam0/poses", b"[" * 5000)
            deadline = time.monotonic() + 5
            while not runtime.counters.rejected_by_reason and time.monotonic() < deadline:
                time.sleep(0.02)
            assert dict(runtime.counters.rejected_by_reason) == {"too_large": 1}
            test_session.put("fleetsight/cam0/poses", poses())
            while not handled and time.monotonic() < deadline:
                time.sleep(0.02)
            assert handled == [len(poses())]
        finally:
            runtime.close()
            worker.join(timeout=5)
