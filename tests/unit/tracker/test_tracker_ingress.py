"""The tracker service's ingress: key mismatch, future stamps, a clock stepped back (live or
restored from the state file) resynchronised after a run of consistent frames, bounded cameras."""

import json
import time

import pytest
from support import loopback_zenoh

from fleetsight.common.codec import encode_message
from fleetsight.common.errors import MessageRejected
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import Pose, PoseSet, Transform
from fleetsight.tracker.deepsort.bookkeeping import FrameClock, FrameRejected
from fleetsight.tracker.service import TrackerService
from fleetsight.tracker.settings import NearestNeighbourSettings, TrackerSettings

pytestmark = pytest.mark.timeout(60)
FRAME_S = 1 / 30


@pytest.fixture(scope="module")
def session():
    with loopback_zenoh(1) as (only,):
        yield only


def robot_pose(x: float) -> Pose:
    at = Transform(translation_m=[x, 0.5, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])
    return Pose(detection_index=0, class_id=0, class_name="robot", score=0.9, camera=at, world=at)


def pose_sample(seq: int, time_s: float, camera="cam0", key_camera=None) -> InboundSample:
    message = PoseSet(
        camera_id=camera,
        seq=seq,
        capture_ns=int(time_s * 1e9),
        solver="test",
        poses=[robot_pose(1.0 + 0.01 * seq)],
    )
    key = keys.data_key(key_camera or camera, "poses")
    return InboundSample(key, encode_message(message), "application/json", None, time.time_ns())


def handle(service: TrackerService, sample: InboundSample) -> str | None:
    """The reason the sample was refused, None when it was tracked."""
    try:
        service.handle(sample)
    except MessageRejected as refusal:
        return refusal.reason
    return None


def track_ids(service: TrackerService, camera="cam0") -> set[int]:
    return {track.track_id for track in service._streams.get(camera).tracker.tracks}


# -- the clock -----------------------------------------------------------------------------------


def refused(clock: FrameClock, seq: int, time_s: float) -> str:
    with pytest.raises(FrameRejected) as refusal:
        clock.advance(seq, time_s, 1.0)
    return refusal.value.reason


def test_a_clock_stepped_back_is_followed_after_a_run_of_consistent_frames():
    clock = FrameClock(resync_after_frames=3)
    clock.advance(1, 100.0, 1.0)
    clock.advance(2, 100.1, 1.0)
    assert refused(clock, 3, 50.0) == "time_backwards"
    assert refused(clock, 4, 50.1) == "time_backwards"
    assert (
        refused(clock, 4, 50.1) == "duplicate"
    )  # a repeat inside the run neither counts nor ends it
    dt_s, notes = clock.advance(5, 50.2, 1.0)
    assert notes == ["clock_resync"] and dt_s == pytest.approx(0.2)
    assert clock.advance(6, 50.3, 1.0)[0] == pytest.approx(0.1)


def test_late_frames_between_good_ones_are_refused_for_ever():
    clock = FrameClock(resync_after_frames=2)
    clock.advance(10, 100.0, 1.0)
    for step in range(1, 6):
        assert refused(clock, 10 + step - 5, 99.0 + 0.01 * step) == "out_of_order"
        clock.advance(10 + step, 100.0 + 0.1 * step, 1.0)  # a good frame ends the run


def test_a_run_that_is_not_consistent_starts_again():
    clock = FrameClock(resync_after_frames=3)
    clock.advance(1, 100.0, 1.0)
    for seq, time_s in [(2, 50.0), (3, 50.1), (4, 60.0), (5, 60.1)]:  # 60.0: 9.9 s after 50.1
        assert refused(clock, seq, time_s) == "time_backwards"
    assert clock.advance(6, 60.2, 1.0)[1] == ["clock_resync"]


def test_without_resynchronisation_the_clock_refuses_every_frame_behind_it():
    clock = FrameClock()
    clock.advance(1, 100.0, 1.0)
    for seq in range(2, 100):
        assert refused(clock, seq, 50.0 + seq * FRAME_S) == "time_backwards"


# -- the service ---------------------------------------------------------------------------------


def test_tracker_follows_a_camera_whose_clock_stepped_back(session):
    settings = TrackerSettings(clock_resync_frames=5)
    service = TrackerService(ServiceRuntime(session, "tracker", "t1"), settings)
    start = time.time()
    for seq in range(6):
        assert handle(service, pose_sample(seq, start + seq * FRAME_S)) is None
    ids = track_ids(service)
    stepped = start - 3600  # the camera host's clock steps back an hour
    reasons = [handle(service, pose_sample(6 + k, stepped + k * FRAME_S)) for k in range(6)]
    assert reasons == ["time_backwards"] * 4 + [None, None]
    assert track_ids(service) == ids  # the same robot keeps its ID across the step
    assert service._streams.get("cam0").tracker.counters.notes["clock_resync"] == 1


def test_nearest_neighbour_follows_a_clock_stepped_back_too(session):
    settings = TrackerSettings(algorithm=NearestNeighbourSettings(), clock_resync_frames=3)
    service = TrackerService(ServiceRuntime(session, "tracker", "t2"), settings)
    start = time.time()
    assert handle(service, pose_sample(1, start)) is None
    assert handle(service, pose_sample(1, start)) == "duplicate"
    reasons = [handle(service, pose_sample(2 + k, start - 60 + k * FRAME_S)) for k in range(4)]
    assert reasons == ["time_backwards", "time_backwards", None, None]


def test_a_restored_future_stamp_is_forgotten(session, tmp_path):
    state_file = tmp_path / "tracker.json"
    settings = TrackerSettings(state_file=str(state_file), clock_resync_frames=5)
    first = TrackerService(ServiceRuntime(session, "tracker", "t3"), settings)
    now = time.time()
    for seq in range(5):
        assert handle(first, pose_sample(seq, now + seq * FRAME_S)) is None
    first._save()
    document = json.loads(state_file.read_text())
    document["cameras"]["cam0"]["last_time_s"] = now + 365 * 86400  # saved from a bad stamp
    state_file.write_text(json.dumps(document))
    restored = TrackerService(ServiceRuntime(session, "tracker", "t4"), settings)
    assert track_ids(restored) == track_ids(first)
    assert handle(restored, pose_sample(10, time.time())) is None  # not refused until a resync


def test_a_restored_stamp_ahead_of_a_stepped_back_clock_resynchronises(session, tmp_path):
    state_file = tmp_path / "tracker.json"
    settings = TrackerSettings(state_file=str(state_file), clock_resync_frames=3)
    first = TrackerService(ServiceRuntime(session, "tracker", "t5"), settings)
    now = time.time()
    assert handle(first, pose_sample(1, now)) is None
    first._save()
    restored = TrackerService(ServiceRuntime(session, "tracker", "t6"), settings)
    behind = now - 30  # the camera restarted with its clock 30 s behind
    reasons = [handle(restored, pose_sample(k, behind + k * FRAME_S)) for k in range(4)]
    assert reasons == ["out_of_order", "time_backwards", None, None]


def test_key_mismatch_and_future_stamps_are_refused_and_counted(session):
    runtime = ServiceRuntime(session, "tracker", "t7")
    service = TrackerService(runtime, TrackerSettings())
    now = time.time()
    runtime.handle_safely(service.handle, pose_sample(1, now, camera="cam0", key_camera="cam1"))
    runtime.handle_safely(service.handle, pose_sample(2, now + 3600))
    runtime.handle_safely(service.handle, pose_sample(3, now))
    status = runtime.status()
    assert status.rejected_by_reason == {"key_mismatch": 1, "future_time": 1}
    assert status.processed == 1 and status.errors == 0
    assert "cam1" not in service._streams  # the key's camera got no state


def test_cameras_are_bounded_and_idle_ones_evicted(session):
    ingress = IngressSettings(max_cameras=2, camera_idle_timeout_s=60.0)
    service = TrackerService(ServiceRuntime(session, "tracker", "t8"), TrackerSettings(), ingress)
    clock = [0.0]
    service._streams._clock = lambda: clock[0]  # the table's monotonic clock, stepped by hand
    now = time.time()
    assert handle(service, pose_sample(1, now, camera="cam0")) is None
    assert handle(service, pose_sample(1, now, camera="cam1")) is None
    assert handle(service, pose_sample(1, now, camera="cam2")) == "too_many_cameras"
    clock[0] = 30.0
    assert handle(service, pose_sample(2, now + FRAME_S, camera="cam0")) is None  # still served
    clock[0] = 70.0  # cam1 silent for 70 s: forgotten, cam2 takes its place
    assert handle(service, pose_sample(3, now + 2 * FRAME_S, camera="cam2")) is None
    assert set(service._streams) == {"cam0", "cam2"}
