"""The README's convention example through the real default pipeline (`fleetsight up`: the arena
camera, the keypoint network, PnP-FT, DeepSORT): issue 19 found every non-default convention
answering 500 once DeepSORT's 8x8 covariances reached the gateway. Value checks against hand
cases are in tests/unit/gateway; here the real processes, the real wire and uvicorn."""

import json
import time

import httpx
import numpy as np
import pytest
from support import FULL_PIPELINE
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from fleetsight.common.codec import encode_message
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import Track, TrackSet, Transform

pytestmark = pytest.mark.timeout(240)

# Unity x = -ROS y, y = ROS z, z = ROS x; a yaw about ROS z is minus one about Unity y.
UNITY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def unity_jacobian() -> np.ndarray:
    """DeepSORT's (x, y, yaw, z, vx, vy, yaw_rate, vz) in Unity's axes."""
    jacobian = np.zeros((8, 8))
    for block in ((0, 1, 3), (4, 5, 7)):
        jacobian[np.ix_(block, block)] = UNITY
    jacobian[2, 2] = jacobian[6, 6] = -1.0
    return jacobian


@pytest.fixture(scope="module")
def system(module_systems):
    system = module_systems.start(**FULL_PIPELINE)
    system.wait_for(
        lambda: any(t["state"] == "confirmed" and t["covariance"] for t in system.tracks()),
        150,
        "a confirmed DeepSORT track with its covariance",
    )
    return system


def test_the_readme_example_answers_converted_tracks(system):
    """curl '.../v1/tracks?frame=unity&quaternion=xyzw', compared with the native answer for the
    same frame (the pipeline moves on between two requests: retried until both have one seq)."""
    for _ in range(100):
        native = httpx.get(system.url + "/v1/tracks", timeout=5).json()["sets"][0]
        response = httpx.get(
            system.url + "/v1/tracks", params={"frame": "unity", "quaternion": "xyzw"}, timeout=5
        )
        assert response.status_code == 200, response.text
        converted = response.json()["sets"][0]
        if converted["seq"] == native["seq"] and native["tracks"]:
            break
    else:
        pytest.fail("never got the native and the converted answer for one frame")
    assert converted["convention"] == {"frame": "unity", "quaternion": "xyzw", "units": "m"}
    assert native["tracker"] == "deepsort" and native["frame_id"] == "world"
    for original, track in zip(native["tracks"], converted["tracks"], strict=True):
        assert np.shape(original["covariance"]) == (8, 8)
        np.testing.assert_allclose(
            track["pose"]["translation_m"],
            UNITY @ original["pose"]["translation_m"],
            atol=1e-9,
        )
        jacobian = unity_jacobian()
        np.testing.assert_allclose(
            track["covariance"],
            jacobian @ np.asarray(original["covariance"]) @ jacobian.T,
            atol=1e-12,
        )


def test_one_track_and_the_stream_in_other_conventions(system):
    track_id = next(t["track_id"] for t in system.tracks())
    one = httpx.get(
        f"{system.url}/v1/tracks/{track_id}", params={"frame": "ned", "units": "mm"}, timeout=5
    )
    # 404 only if the track ended between the two requests; never a 500.
    assert one.status_code in (200, 404), one.text
    if one.status_code == 200:
        assert "translation_mm" in one.json()["track"]["pose"]
    url = system.url.replace("http", "ws") + "/v1/stream/tracks?frame=unity&quaternion=wxyz"
    with connect(url, open_timeout=10) as socket:
        message = json.loads(socket.recv(timeout=10))
    assert message["type"] == "tracks", message
    assert message["data"]["convention"]["frame"] == "unity"
    assert all("rotation_wxyz" in t["pose"] for t in message["data"]["tracks"])


def test_an_unknown_class_is_refused_with_the_robot_classes(system):
    response = httpx.get(system.url + "/v1/tracks", params={"class": "banana"}, timeout=5)
    assert response.status_code == 400
    assert "classes: 0 mecanum_arm, 1 mecanum_standard, 2 omni_3wheel" in response.json()["message"]


def test_a_message_it_cannot_convert_is_a_json_500_and_a_close_1011(system):
    """Through uvicorn: a TrackSet (valid on the wire) whose covariance has no known layout, played
    on the system's router for a camera of its own."""
    assert _gateway_errors(system) == 0, "a request failed inside the gateway before this test"
    odd = TrackSet(
        camera_id="odd0",
        seq=1,
        capture_ns=time.time_ns(),
        tracker="custom",
        frame_id="world",
        tracks=[
            Track(
                track_id=900,
                class_id=0,
                class_name="mecanum_arm",
                state="confirmed",
                pose=Transform(translation_m=[1.0, 2.0, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0]),
                covariance=[[0.0] * 5 for _ in range(5)],
                age=1,
                hits=1,
                time_since_update=0,
            )
        ],
    )
    key = keys.data_key("odd0", "tracks")
    url = system.url.replace("http", "ws") + "/v1/stream/tracks?camera=odd0&frame=unity"
    with open_session(ZenohSettings(connect=[system.router_endpoint])) as session:
        with connect(url, open_timeout=10) as socket:
            for seq in range(1, 100):  # until the gateway's bridge has it and the socket speaks
                session.put(key, encode_message(odd.model_copy(update={"seq": seq})))
                try:
                    error = json.loads(socket.recv(timeout=0.2))
                    break
                except TimeoutError:
                    continue
            else:
                pytest.fail("the stream never answered")
            with pytest.raises(ConnectionClosed) as closed:
                socket.recv(timeout=10)
    assert error["type"] == "error" and error["error"] == "unconvertible_message"
    assert "track 900: a covariance of shape 5x5 has no known layout" in error["message"]
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1011
    response = httpx.get(system.url + "/v1/tracks", params={"camera": "odd0", "frame": "unity"})
    assert response.status_code == 500
    assert response.json()["error"] == "unconvertible_message"
    native = httpx.get(system.url + "/v1/tracks", params={"camera": "odd0"}, timeout=5)
    assert native.status_code == 200 and native.json()["count"] == 1
    system.wait_for(lambda: _gateway_errors(system) >= 2, 10, "both failures counted")


def _gateway_errors(system) -> int:
    rows = system.get("/v1/health")["services"]
    return next(r["status"]["errors"] for r in rows if r["service"] == "gateway" and r["status"])
