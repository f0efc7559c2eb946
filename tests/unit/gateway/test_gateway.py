"""The gateway app in process, its state fed directly (the Zenoh bridge is tested end to end)."""

import time

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from support import service_status

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.proto.messages import Pose, PoseSet, ServiceStatus, Track, TrackSet, Transform
from fleetsight.settings import FleetSightSettings

ORIGIN = Transform(translation_m=[0.5, 0.25, 0.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])


def tracks(camera="cam0", seq=1, ids=(1, 2), class_names=("leader", "follower")) -> TrackSet:
    return TrackSet(
        camera_id=camera,
        seq=seq,
        capture_ns=time.time_ns(),
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=i,
                class_id=k,
                class_name=class_names[k],
                state="confirmed",
                pose=ORIGIN,
                age=5,
                hits=5,
                time_since_update=0,
            )
            for k, i in enumerate(ids)
        ],
    )


def status(service="camera", instance="cam0", camera="cam0", state="running") -> ServiceStatus:
    return service_status(service, instance, camera=camera, state=state, fps=30.0)


@pytest.fixture
def app_parts():
    state, hub = LiveState(), StreamHub()
    app = create_app(FleetSightSettings(), state=state, hub=hub)
    with TestClient(app) as client:
        yield client, state, hub


def test_tracks_with_filters(app_parts):
    client, state, _ = app_parts
    state.put_tracks(tracks("cam0", ids=(1, 2)))
    state.put_tracks(tracks("cam1", ids=(3, 4)))
    body = client.get("/v1/tracks").json()
    assert body["count"] == 4 and {s["camera_id"] for s in body["sets"]} == {"cam0", "cam1"}
    assert client.get("/v1/tracks", params={"camera": "cam1"}).json()["count"] == 2
    assert [
        t["track_id"]
        for s in client.get("/v1/tracks", params={"id": "1,4"}).json()["sets"]
        for t in s["tracks"]
    ] == [1, 4]
    assert client.get("/v1/tracks", params={"class": "follower"}).json()["count"] == 2
    assert client.get("/v1/tracks", params={"class": "0"}).json()["count"] == 2


def test_one_track(app_parts):
    client, state, _ = app_parts
    state.put_tracks(tracks("cam0", seq=9, ids=(7,)))
    body = client.get("/v1/tracks/7").json()
    assert body["camera_id"] == "cam0" and body["seq"] == 9 and body["track"]["track_id"] == 7
    missing = client.get("/v1/tracks/8")
    assert missing.status_code == 404 and "no track with id 8" in missing.json()["message"]


@pytest.mark.parametrize(
    "path, params, status_code, fragment",
    [
        ("/v1/tracks", {"camera": "a/b"}, 400, "camera"),
        ("/v1/tracks", {"id": "1,x"}, 400, "'x' is not a non-negative integer"),
        ("/v1/tracks", {"class": "no spaces"}, 400, "class"),
        ("/v1/tracks/abc", {}, 422, "track_id"),
        ("/v1/tracks/-1", {}, 422, "track_id"),
        ("/v1/poses", {"camera": "*"}, 400, "camera"),
    ],
)
def test_bad_parameters_get_json_errors(app_parts, path, params, status_code, fragment):
    client, _, _ = app_parts
    response = client.get(path, params=params)
    assert response.status_code == status_code
    body = response.json()
    assert body["error"] == "invalid_parameter" and fragment in body["message"]


def test_poses(app_parts):
    client, state, _ = app_parts
    pose = Pose(
        detection_index=0, class_id=0, class_name="robot", score=0.9, camera=ORIGIN, world=ORIGIN
    )
    state.put_poses(PoseSet(camera_id="cam0", seq=3, capture_ns=1, solver="planar", poses=[pose]))
    body = client.get("/v1/poses").json()
    assert body["count"] == 1 and body["sets"][0]["poses"][0]["world"]["translation_m"] == [
        0.5,
        0.25,
        0.0,
    ]


def test_health_and_cameras():
    # A config that runs the camera alone: its one instance decides health (the comparison of
    # the whole pipeline with what runs is tests/unit/gateway/test_health.py).
    state = LiveState()
    app = create_app(FleetSightSettings(supervisor={"services": ["camera"]}), state=state)
    client = TestClient(app)
    health = client.get("/v1/health").json()
    assert health["status"] == "degraded" and health["reasons"] == [
        "camera-cam0: never started (not seen on Zenoh)"
    ]
    state.set_alive("camera", "cam0", True)
    state.put_status(status())
    state.put_tracks(tracks("cam0", seq=4))
    health = client.get("/v1/health").json()
    assert health["status"] == "ok"
    assert (
        health["services"][0]["service"] == "camera"
        and health["services"][0]["status"]["fps"] == 30.0
    )
    camera = client.get("/v1/cameras").json()["cameras"][0]
    assert camera["camera_id"] == "cam0" and camera["last_seq"] == 4 and camera["tracks"] == 2
    state.set_alive("camera", "cam0", False)
    assert client.get("/v1/health").json()["status"] == "degraded"


def test_openapi_is_served(app_parts):
    client, _, _ = app_parts
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/v1/health", "/v1/cameras", "/v1/tracks", "/v1/tracks/{track_id}", "/v1/poses"} <= set(
        paths
    )
    assert client.get("/docs").status_code == 200


def test_websocket_streams_and_counts_drops_per_client(app_parts):
    client, _, hub = app_parts
    with client.websocket_connect("/v1/stream/tracks?max_rate_hz=2") as slow:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks(seq=0))
        first = slow.receive_json()
        assert first["type"] == "tracks" and first["dropped"] == 0 and first["data"]["seq"] == 0
        for seq in range(1, 11):
            client.portal.call(hub.publish, "tracks", tracks(seq=seq))
        second = slow.receive_json()
        assert (
            second["data"]["seq"] == 10 and second["dropped"] == 9 and second["dropped_total"] == 9
        )


def test_websocket_filters(app_parts):
    client, _, hub = app_parts
    with client.websocket_connect("/v1/stream/tracks?camera=cam1&ids=4") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks("cam0", ids=(1, 2)))
        client.portal.call(hub.publish, "tracks", tracks("cam1", ids=(3, 4)))
        message = socket.receive_json()
        assert message["data"]["camera_id"] == "cam1"
        assert [t["track_id"] for t in message["data"]["tracks"]] == [4]


def test_pose_stream(app_parts):
    client, _, hub = app_parts
    with client.websocket_connect("/v1/stream/poses") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks())  # not for this stream
        client.portal.call(
            hub.publish, "poses", PoseSet(camera_id="cam0", seq=5, capture_ns=1, solver="s")
        )
        assert socket.receive_json()["data"]["seq"] == 5


@pytest.mark.parametrize(
    "query, fragment",
    [
        ("max_rate_hz=0", "max_rate_hz"),
        ("max_rate_hz=fast", "not a number"),
        ("ids=a", "ids"),
        ("camera=%2A", "camera"),
        ("colour=red", "unknown parameter"),
    ],
)
def test_websocket_bad_parameters(app_parts, query, fragment):
    client, _, _ = app_parts
    with client.websocket_connect(f"/v1/stream/tracks?{query}") as socket:
        error = socket.receive_json()
        assert error["type"] == "error" and fragment in error["message"]
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
        assert closed.value.code == 1008


def test_a_closed_client_is_forgotten(app_parts):
    client, _, hub = app_parts
    with client.websocket_connect("/v1/stream/tracks"):
        _wait_for_clients(hub, 1)
    _wait_for_clients(hub, 0)


def _wait_for_clients(hub: StreamHub, count: int) -> None:
    deadline = time.monotonic() + 5
    while hub.client_count != count:
        assert time.monotonic() < deadline, (
            f"expected {count} stream clients, have {hub.client_count}"
        )
        time.sleep(0.01)


def test_rest_conventions(app_parts):
    client, state, _ = app_parts
    state.put_tracks(tracks("cam0", ids=(1,)))
    track = client.get("/v1/tracks", params={"frame": "ned", "units": "mm"}).json()["sets"][0][
        "tracks"
    ][0]
    assert track["pose"]["translation_mm"] == pytest.approx([250.0, 500.0, 0.0])
    one = client.get("/v1/tracks/1", params={"quaternion": "wxyz"}).json()["track"]
    assert one["pose"]["rotation_wxyz"] == pytest.approx([1.0, 0.0, 0.0, 0.0])
    bad = client.get("/v1/tracks", params={"frame": "ecef"})
    assert (
        bad.status_code == 400
        and "frame: 'ecef' is not one of enu, ned, unity" in bad.json()["message"]
    )


def test_websocket_conventions(app_parts):
    client, _, hub = app_parts
    with client.websocket_connect("/v1/stream/tracks?frame=unity") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks(ids=(1,)))
        message = socket.receive_json()
        assert message["data"]["tracks"][0]["pose"]["translation_m"] == pytest.approx(
            [-0.25, 0.0, 0.5]
        )
        assert message["data"]["convention"]["frame"] == "unity"
