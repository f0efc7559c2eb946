"""The bounded track history, SE(3) interpolation, /v1/tracks/{id}/history and /v1/poses/at."""

import math
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from fleetsight.common.geometry import quaternion_from_yaw, yaw_from_quaternion
from fleetsight.gateway.app import create_app
from fleetsight.gateway.history import TrackHistory, slerp
from fleetsight.gateway.state import LiveState
from fleetsight.proto.messages import Track, TrackSet, Transform

NOW = 1_800_000_000_000_000_000
MS = 1_000_000


def track_set(capture_ns, poses, camera="cam0"):
    """poses: {track_id: (x, y, yaw) or None (no pose)}."""
    return TrackSet(
        camera_id=camera,
        seq=capture_ns // MS % 10**6,
        capture_ns=capture_ns,
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=i,
                class_id=0,
                class_name="mecanum_arm",
                state="confirmed",
                pose=None
                if p is None
                else Transform(
                    translation_m=[p[0], p[1], 0.0], rotation_xyzw=quaternion_from_yaw(p[2])
                ),
                age=1,
                hits=1,
                time_since_update=0,
            )
            for i, p in poses.items()
        ],
    )


def test_slerp_is_the_rotation_halfway_along_the_shorter_arc():
    a, b = quaternion_from_yaw(0.1), quaternion_from_yaw(1.1)
    assert yaw_from_quaternion(slerp(tuple(a), tuple(b), 0.5)) == pytest.approx(0.6)
    # Across +-pi, and with q1 given as -q1: still the short way round.
    a, b = quaternion_from_yaw(3.0), [-v for v in quaternion_from_yaw(-3.0)]
    yaw = yaw_from_quaternion(slerp(tuple(a), tuple(b), 0.5))
    assert abs(abs(yaw) - math.pi) < 1e-9
    assert np.linalg.norm(slerp((0, 0, 0, 1), (0, 0, 0.001, 1), 0.3)) == pytest.approx(1.0)


def test_history_keeps_the_window_and_the_sample_bound():
    history = TrackHistory(window_s=1.0, max_samples=100)
    for k in range(30):  # 3 s at 10 Hz
        history.put(track_set(NOW + k * 100 * MS, {1: (k, 0, 0)}), now_ns=NOW + k * 100 * MS)
    samples = history.samples(1, 0, NOW * 2)
    assert [s.translation_m[0] for s in samples] == list(range(19, 30))  # the last second
    bounded = TrackHistory(window_s=100.0, max_samples=25)
    for k in range(30):
        bounded.put(track_set(NOW + k * MS, {1: (k, 0, 0), 2: (k, 1, 0)}), now_ns=NOW)
    assert len(bounded) == 25
    assert bounded.samples(1, 0, NOW * 2)[-1].translation_m[0] == 29


def test_a_sample_older_than_its_track_is_refused():
    history = TrackHistory()
    history.put(track_set(NOW, {1: (0, 0, 0)}), now_ns=NOW)
    history.put(track_set(NOW - MS, {1: (5, 0, 0)}), now_ns=NOW)
    assert len(history) == 1 and history.out_of_order == 1


def test_pose_at_interpolates_translation_and_rotation():
    history = TrackHistory()
    history.put(track_set(NOW, {1: (0.0, 0.0, 0.0), 2: None}), now_ns=NOW)
    history.put(track_set(NOW + 100 * MS, {1: (1.0, 2.0, 1.0), 2: None}), now_ns=NOW)
    (found,) = history.poses_at(NOW + 25 * MS)  # track 2 has no pose: left out
    assert found.translation_m == pytest.approx([0.25, 0.5, 0.0])
    assert yaw_from_quaternion(found.rotation_xyzw) == pytest.approx(0.25)
    assert history.poses_at(NOW - MS) == [] and history.poses_at(NOW + 101 * MS) == []
    (exact,) = history.poses_at(NOW + 100 * MS)
    assert exact.before is exact.after and exact.translation_m == pytest.approx([1.0, 2.0, 0.0])


@pytest.fixture
def client_and_state():
    state = LiveState()
    from fleetsight.settings import FleetSightSettings

    with TestClient(create_app(FleetSightSettings(), state=state)) as client:
        yield client, state


def test_poses_at_and_history_endpoints(client_and_state):
    client, state = client_and_state
    t0 = time.time_ns() - 2_000 * MS
    for k in range(5):
        state.put_tracks(track_set(t0 + k * 100 * MS, {3: (k * 0.1, 0.0, 0.0)}))
    body = client.get("/v1/poses/at", params={"t": (t0 + 150 * MS) / 1e9}).json()
    (robot,) = body["robots"]
    assert robot["track_id"] == 3 and robot["interpolated"] is True
    assert robot["pose"]["translation_m"][0] == pytest.approx(0.15, abs=1e-6)
    assert robot["before_ms"] == pytest.approx(50, abs=0.01)
    assert robot["after_ms"] == pytest.approx(50, abs=0.01)
    assert 1849 <= robot["age_ms"] < 60_000  # now - t, however slow this machine is
    # The asked convention applies: NED swaps x and y.
    ned = client.get("/v1/poses/at", params={"t": (t0 + 150 * MS) / 1e9, "frame": "ned"}).json()
    assert ned["robots"][0]["pose"]["translation_m"][1] == pytest.approx(0.15, abs=1e-6)
    # Relative time: -1.0 is a second ago, after the last sample: nothing to interpolate.
    assert client.get("/v1/poses/at", params={"t": -1.0}).json()["count"] == 0
    history = client.get("/v1/tracks/3/history", params={"since": (t0 + 100 * MS) / 1e9}).json()
    assert [s["pose"]["translation_m"][0] for s in history["samples"]] == pytest.approx(
        [0.1, 0.2, 0.3, 0.4]
    )
    assert client.get("/v1/tracks/4/history").json()["count"] == 0


@pytest.mark.parametrize(
    "path, params, fragment",
    [
        ("/v1/poses/at", {}, "t: Field required"),
        ("/v1/poses/at", {"t": "now"}, "t: Input should be a valid number"),
        ("/v1/poses/at", {"t": "1.8e18"}, "t: Input should be less than or equal to 100000000000"),
        ("/v1/tracks/1/history", {"since": "-1e9"}, "since: Input should be greater than"),
    ],
)
def test_bad_times_say_why(client_and_state, path, params, fragment):
    client, _ = client_and_state
    response = client.get(path, params=params)
    assert response.status_code == 422 and fragment in response.json()["message"]
