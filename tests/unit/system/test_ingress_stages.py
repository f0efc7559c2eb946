"""Every stage refuses a message whose key and payload disagree on the camera (key_mismatch) and
a stamp from the future (future_time), counts it, and keeps serving; per-camera state is bounded
in the pose service and the gateway (the tracker's: tests/unit/tracker/test_tracker_ingress.py).
The services' real handlers on a real Zenoh session."""

import time

import pytest
from support import loopback_zenoh

from fleetsight.bench import fuzz_cases as cases
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.codec import encode_message
from fleetsight.common.errors import MessageRejected
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.detector.service import DetectorService
from fleetsight.detector.settings import ColourBlobSettings, DetectorSettings
from fleetsight.gateway.bridge import ZenohBridge
from fleetsight.gateway.state import MAX_INSTANCES, LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.pose.service import PoseService
from fleetsight.pose.settings import PoseSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet, PoseSet, TrackSet

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def session():
    with loopback_zenoh(1) as (only,):
        yield only


def on_key(sample: InboundSample, camera: str) -> InboundSample:
    _, topic = keys.parse_data_key(sample.key)
    return InboundSample(
        keys.data_key(camera, topic),
        sample.payload,
        sample.encoding,
        sample.attachment,
        sample.received_ns,
    )


def json_sample(topic, message) -> InboundSample:
    return InboundSample(
        keys.data_key(message.camera_id, topic),
        encode_message(message),
        "application/json",
        None,
        time.time_ns(),
    )


def counted(runtime: ServiceRuntime, handler, samples) -> dict[str, int]:
    for sample in samples:
        runtime.handle_safely(handler, sample)
    status = runtime.status()
    assert status.errors == 0
    return status.rejected_by_reason


def test_detector_refuses_a_frame_on_another_cameras_key(session):
    runtime = ServiceRuntime(session, "detector", "d")
    detector = DetectorService(runtime, DetectorSettings(model=ColourBlobSettings()))
    good = cases.good_frame()
    assert counted(runtime, detector.handle, [on_key(good, "intruder"), good]) == {
        "key_mismatch": 1
    }
    assert runtime.counters.processed == 1


def test_pose_refuses_detections_and_tracks_on_another_cameras_key(session):
    runtime = ServiceRuntime(session, "pose", "p")
    pose = PoseService(runtime, PoseSettings(), {"cam0": CameraCalibration()}, SimpleRobotModel())
    detections, tracks = cases.good_json("detections"), cases.good_json("tracks")
    samples = [on_key(detections, "cam1"), on_key(tracks, "cam1"), detections, tracks]
    assert counted(runtime, pose.handle, samples) == {"key_mismatch": 2}
    assert runtime.counters.processed == 1
    assert set(pose._cameras) == {"cam0"}


def test_pose_keeps_priors_only_for_cameras_it_solves(session):
    runtime = ServiceRuntime(session, "pose", "p2")
    calibrations = {f"cam{i}": CameraCalibration() for i in range(3)}
    ingress = IngressSettings(max_cameras=2)
    pose = PoseService(runtime, PoseSettings(), calibrations, SimpleRobotModel(), ingress)
    now = time.time_ns()
    for camera in ("cam0", "cam1", "cam2"):
        message = DetectionSet(
            camera_id=camera,
            seq=1,
            capture_ns=now,
            image_width=640,
            image_height=480,
            detector="t",
        )
        runtime.handle_safely(pose.handle, json_sample("detections", message))
    for camera in ("cam2", "cam9"):  # tracks of cameras the service does not solve: no room
        message = TrackSet(camera_id=camera, seq=1, capture_ns=now, tracker="t", frame_id="world")
        runtime.handle_safely(pose.handle, json_sample("tracks", message))
    assert runtime.status().rejected_by_reason == {"too_many_cameras": 1}
    assert set(pose._cameras) == {"cam0", "cam1"}


def test_gateway_refuses_mismatched_keys_and_future_stamps(session):
    runtime = ServiceRuntime(session, "gateway", "g")
    state = LiveState()
    bridge = ZenohBridge(runtime, state, StreamHub())
    tracks, poses = cases.good_json("tracks"), cases.good_json("poses")
    future = TrackSet(
        camera_id="cam0",
        seq=2,
        capture_ns=time.time_ns() + 3600 * 10**9,
        tracker="t",
        frame_id="world",
    )
    status = cases.status_message("tracker", "a")
    spoofed = InboundSample(
        keys.status_key("detector", "a"), encode_message(status), "application/json", None, 0
    )
    samples = [
        on_key(tracks, "cam1"),
        on_key(poses, "intruder"),
        json_sample("tracks", future),
        spoofed,
        tracks,
        poses,
    ]
    assert counted(runtime, bridge.handle, samples) == {
        "key_mismatch": 3,
        "future_time": 1,
    }
    assert set(state.tracks()) == {"cam0"} and set(state.poses()) == {"cam0"}
    assert state.health() == []  # the spoofed status was not filed under either name


def test_gateway_state_is_bounded_and_forgets_silent_cameras():
    state = LiveState(ingress=IngressSettings(max_cameras=2, camera_idle_timeout_s=60.0))
    clock = [0.0]
    # The tables' monotonic clock, stepped by hand (the cameras heard, and their tracks).
    state._received._clock = state._tracks._clock = lambda: clock[0]
    now = time.time_ns()

    def tracks(camera):
        return TrackSet(camera_id=camera, seq=1, capture_ns=now, tracker="t", frame_id="world")

    state.put_tracks(tracks("cam0"))
    state.put_tracks(tracks("cam1"))
    with pytest.raises(MessageRejected) as refused:
        state.put_tracks(tracks("cam2"))
    assert refused.value.reason == "too_many_cameras"
    clock[0] = 61.0
    assert state.tracks() == {}  # both silent past the timeout: no longer served
    state.put_tracks(tracks("cam2"))
    assert set(state.tracks()) == {"cam2"}


def test_poses_of_a_stamp_within_the_skew_are_served(session):
    runtime = ServiceRuntime(session, "gateway", "g2")
    bridge = ZenohBridge(runtime, LiveState(), StreamHub())
    ahead = PoseSet(camera_id="cam0", seq=1, capture_ns=time.time_ns() + 10**9, solver="t")
    assert counted(runtime, bridge.handle, [json_sample("poses", ahead)]) == {}


def test_statuses_of_invented_instances_do_not_lock_out_real_ones():
    state = LiveState()
    state.set_alive("tracker", "real", True)
    state.put_status(cases.status_message("tracker", "real"))
    for index in range(MAX_INSTANCES + 10):  # a flood of instances with no liveliness token
        state.put_status(cases.status_message("forged", f"i{index}"))
    state.put_status(cases.status_message("detector", "late"))  # starts after the flood
    names = {(row.service, row.instance) for row in state.health()}
    assert ("tracker", "real") in names and ("detector", "late") in names
    assert len(names) == MAX_INSTANCES
    for index in range(MAX_INSTANCES - 1):  # with tracker/real: every slot alive
        state.set_alive("alive", f"a{index}", True)
        state.put_status(cases.status_message("alive", f"a{index}"))
    with pytest.raises(MessageRejected) as refused:  # every slot held by a live instance
        state.put_status(cases.status_message("detector", "one-more"))
    assert refused.value.reason == "too_many_instances"
