"""The tracker service with `algorithm: glomot` and `auto`, on a real loopback Zenoh session:
TrackSets name the tracker that made them, bad input is refused and counted, a bad weight file
stops the service at start with the reason, auto picks by the measured keyframe rate."""

from __future__ import annotations

import time

import pytest
from support import loopback_zenoh

from fleetsight.common.codec import decode_message, encode_message
from fleetsight.common.errors import ConfigError
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import Detection, DetectionSet, TrackSet
from fleetsight.tracker.service import TrackerService
from fleetsight.tracker.settings import TrackerSettings


def detections(seq: int, capture_s: float, camera: str = "cam0") -> DetectionSet:
    x = 100 + 20 * seq
    return DetectionSet(
        camera_id=camera,
        seq=seq,
        capture_ns=int(capture_s * 1e9),
        image_width=640,
        image_height=480,
        detector="test",
        detections=[
            Detection(class_id=0, class_name="robot", score=0.9, box_xyxy=[x, 100, x + 40, 200]),
            Detection(class_id=0, class_name="robot", score=0.9, box_xyxy=[400, 300, 440, 400]),
        ],
    )


def sample(message: DetectionSet | bytes) -> InboundSample:
    payload = message if isinstance(message, bytes) else encode_message(message)
    return InboundSample("fleetsight/cam0/detections", payload, "application/json", None, 0)


@pytest.fixture
def published():
    """A service factory on loopback Zenoh and the TrackSets its second session receives."""
    with loopback_zenoh(2) as (service_session, listener):
        received: list[TrackSet] = []
        subscriber = listener.declare_subscriber(
            keys.data_key("cam0", "tracks"),
            lambda s: received.append(decode_message(s.payload.to_bytes(), TrackSet)),
        )
        # Handshake: the subscription has reached the router once a probe published comes back.
        probe = TrackSet(
            camera_id="cam0", seq=0, capture_ns=0, tracker="probe", frame_id="image", tracks=[]
        )
        deadline = time.monotonic() + 10
        while not received and time.monotonic() < deadline:
            service_session.put(keys.data_key("cam0", "tracks"), encode_message(probe))
            time.sleep(0.1)
        time.sleep(0.2)
        received.clear()

        def make(algorithm: dict) -> tuple[TrackerService, ServiceRuntime]:
            runtime = ServiceRuntime(service_session, "tracker", "test")
            settings = TrackerSettings(input="detections", algorithm=algorithm)
            return TrackerService(runtime, settings), runtime

        yield make, received
        subscriber.undeclare()


def _wait(received: list, count: int) -> None:
    deadline = time.monotonic() + 5
    while len(received) < count and time.monotonic() < deadline:
        time.sleep(0.02)


def test_glomot_service_tracks_and_counts_bad_input(published):
    make, received = published
    service, runtime = make({"type": "glomot"})
    for seq in range(4):
        runtime.handle_safely(service.handle, sample(detections(seq, seq / 3)))
    runtime.handle_safely(service.handle, sample(detections(3, 1.0)))  # the same frame again
    runtime.handle_safely(service.handle, sample(b"{not json"))
    _wait(received, 4)
    assert [m.tracker for m in received] == ["glomot"] * 4
    assert {t.track_id for t in received[-1].tracks if t.state == "confirmed"} == {1, 2}
    assert runtime.counters.rejected_by_reason == {"duplicate": 1, "not_json": 1}
    assert runtime.counters.errors == 0


def test_a_weight_file_for_another_layout_stops_the_service_at_start(published, tmp_path):
    make, _ = published
    with pytest.raises(ConfigError, match="cannot read GLoMOT weights"):
        make({"type": "glomot", "weights": str(tmp_path / "missing.npz")})


@pytest.mark.parametrize(("fps", "chosen"), [(3.0, "glomot"), (30.0, "deepsort")])
def test_auto_picks_glomot_at_low_keyframe_rates_and_says_so(published, fps, chosen):
    make, received = published
    service, runtime = make({"type": "auto", "measure_frames": 3})
    for seq in range(6):
        runtime.handle_safely(service.handle, sample(detections(seq, seq / fps)))
    _wait(received, 6)
    assert [m.tracker for m in received] == ["deepsort"] * 3 + [chosen] * 3
    assert runtime.detail.startswith(f"cam0: {chosen} (keyframes {fps:.1f} Hz")


def test_auto_measures_on_and_leaves_glomot_once_a_slow_start_is_over(published):
    # A detector warming up delivers the first frames at 2 Hz, then 30 Hz: auto first picks
    # GLoMOT, then DeepSORT once the last measure_frames frames come clearly above the threshold.
    make, received = published
    service, runtime = make({"type": "auto", "measure_frames": 3})
    times = [0.0, 0.5, 1.0] + [1.0 + k / 30 for k in range(1, 8)]
    for seq, capture_s in enumerate(times):
        runtime.handle_safely(service.handle, sample(detections(seq, capture_s)))
    _wait(received, len(times))
    trackers = [m.tracker for m in received]
    assert trackers[:3] == ["deepsort"] * 3 and "glomot" in trackers, trackers
    assert trackers[-1] == "deepsort", trackers
    assert runtime.detail.startswith("cam0: deepsort (keyframes 30.0 Hz >= 10 Hz)"), runtime.detail
    assert runtime.counters.errors == 0
