"""WebSocket streams: field selection, age_ms, the bound on clients, stale-camera notices."""

import time

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.proto.messages import Track, TrackSet, Transform
from fleetsight.settings import FleetSightSettings


def tracks(camera="cam0", age_ms=0.0) -> TrackSet:
    return TrackSet(
        camera_id=camera,
        seq=1,
        capture_ns=time.time_ns() - int(age_ms * 1e6),
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=1,
                class_id=0,
                class_name="mecanum_arm",
                state="confirmed",
                pose=Transform(translation_m=[1, 2, 0], rotation_xyzw=[0, 0, 0, 1]),
                age=1,
                hits=1,
                time_since_update=0,
            )
        ],
    )


@pytest.fixture
def served():
    def make(**gateway):
        hub = StreamHub()
        app = create_app(
            FleetSightSettings.model_validate({"gateway": gateway}), state=LiveState(), hub=hub
        )
        return TestClient(app), hub

    return make


def _wait_for_clients(hub, count):
    deadline = time.monotonic() + 5
    while hub.client_count != count:
        assert time.monotonic() < deadline
        time.sleep(0.01)


def test_fields_and_age(served):
    client, hub = served()
    with client, client.websocket_connect("/v1/stream/tracks?fields=track_id,pose") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks(age_ms=120.0))
        message = socket.receive_json()
    assert set(message) == {"type", "dropped", "dropped_total", "age_ms", "stale", "data"}
    assert 120.0 <= message["age_ms"] < 5000 and message["stale"] is False
    assert message["data"]["tracks"] == [
        {"track_id": 1, "pose": {"translation_m": [1.0, 2.0, 0.0], "rotation_xyzw": [0, 0, 0, 1]}}
    ]


def test_an_unknown_field_is_refused_with_the_choices(served):
    client, _ = served()
    with client, client.websocket_connect("/v1/stream/poses?fields=track_id") as socket:
        error = socket.receive_json()
        assert "'track_id' is not a field of a pose" in error["message"]
        assert "detection_index" in error["message"]
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
        assert closed.value.code == 1008


def test_old_data_is_flagged_stale(served):
    client, hub = served(stale_camera_s=0.5)
    with client, client.websocket_connect("/v1/stream/tracks") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks(age_ms=900.0))
        assert socket.receive_json()["stale"] is True


def test_clients_beyond_the_bound_are_closed_with_1013(served):
    client, hub = served(max_stream_clients=2)
    with (
        client,
        client.websocket_connect("/v1/stream/tracks"),
        client.websocket_connect("/v1/stream/poses"),
    ):
        _wait_for_clients(hub, 2)
        with client.websocket_connect("/v1/stream/tracks") as third:
            error = third.receive_json()
            assert error["error"] == "too_many_clients" and "at most 2" in error["message"]
            with pytest.raises(WebSocketDisconnect) as closed:
                third.receive_json()
            assert closed.value.code == 1013
        metrics = client.get("/metrics").text
    assert 'fleetsight_ws_refused_total{reason="too_many_clients"} 1.0' in metrics
    assert 'fleetsight_ws_clients{stream="tracks"} 1.0' in metrics


def test_a_silent_camera_gets_a_stale_notice_then_a_live_one(served):
    client, hub = served(stale_camera_s=0.2)
    with client, client.websocket_connect("/v1/stream/tracks?camera=cam0") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks("cam1"))  # not this client's camera
        client.portal.call(hub.publish, "tracks", tracks("cam0"))
        assert socket.receive_json()["type"] == "tracks"
        notice = socket.receive_json()  # within a few check periods of 0.2 s
        assert notice["type"] == "stale" and notice["camera_id"] == "cam0"
        assert notice["silent_s"] >= 0.2  # rounded in the notice
        client.portal.call(hub.publish, "tracks", tracks("cam0"))
        assert socket.receive_json() == {"type": "live", "camera_id": "cam0"}
        assert socket.receive_json()["type"] == "tracks"
