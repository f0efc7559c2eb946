"""A failure inside a request is a JSON 500 with its reason, counted and logged at a limited rate;
inside a WebSocket it is an error message and close code 1011, never a dropped socket."""

import logging
import time

import pytest
from fastapi.testclient import TestClient
from pipeline_messages import pipeline_messages
from starlette.websockets import WebSocketDisconnect

from fleetsight.gateway.app import create_app
from fleetsight.gateway.conventions import Convention
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.proto.messages import TrackSet
from fleetsight.settings import FleetSightSettings


@pytest.fixture
def gateway():
    state, hub = LiveState(), StreamHub()
    app = create_app(FleetSightSettings(), state=state, hub=hub)
    # raise_server_exceptions stays on: an exception that escaped the gateway would fail the test.
    with TestClient(app) as client:
        state.put_tracks(pipeline_messages().world_tracks)  # once up: not stale on a slow start
        yield client, state, hub, app.state.gateway.counters


@pytest.fixture
def failing_conversion(monkeypatch):
    def fail(self, message):
        raise ValueError("matmul: size 8 is different from 6")

    monkeypatch.setattr(Convention, "apply", fail)
    monkeypatch.setattr(Convention, "apply_track", lambda self, track, frame_id: fail(self, track))


def odd_covariance_tracks() -> TrackSet:
    """A world set whose first track has a 5x5 covariance: valid on the wire, no known layout."""
    tracks = pipeline_messages().world_tracks
    odd = tracks.tracks[0].model_copy(update={"covariance": [[0.0] * 5 for _ in range(5)]})
    return tracks.model_copy(update={"tracks": [odd, *tracks.tracks[1:]]})


@pytest.mark.parametrize("path", ["/v1/tracks", "/v1/tracks/1"])
def test_a_failing_conversion_is_a_json_500_with_its_reason_and_counted(
    gateway, failing_conversion, path, caplog
):
    client, _, _, counters = gateway
    with caplog.at_level(logging.ERROR, logger="fleetsight.gateway"):
        responses = [client.get(path, params={"frame": "unity"}) for _ in range(3)]
    for response in responses:
        assert response.status_code == 500
        assert response.headers["content-type"] == "application/json"
        assert response.json() == {
            "error": "internal_error",
            "message": f"GET {path} failed inside the gateway: "
            "ValueError: matmul: size 8 is different from 6",
        }
    assert counters.errors == 3
    # Logged once with its traceback; the next two within the period are held back.
    logged = [r for r in caplog.records if r.name == "fleetsight.gateway"]
    assert len(logged) == 1 and logged[0].exc_info is not None
    assert f"GET {path} failed" in logged[0].getMessage()


def test_a_covariance_of_unknown_layout_is_a_500_that_names_it(gateway):
    client, state, _, counters = gateway
    state.put_tracks(odd_covariance_tracks())
    response = client.get("/v1/tracks", params={"units": "mm"})
    assert response.status_code == 500
    body = response.json()
    assert body["error"] == "unconvertible_message"
    assert "track 1: a covariance of shape 5x5 has no known layout" in body["message"]
    assert counters.errors == 1
    assert client.get("/v1/tracks").status_code == 200  # served as published


def test_a_failing_websocket_gets_an_error_message_and_close_1011(gateway, failing_conversion):
    client, _, hub, counters = gateway
    with client.websocket_connect("/v1/stream/tracks?frame=unity") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", pipeline_messages().world_tracks)
        error = socket.receive_json()
        assert error["type"] == "error" and error["error"] == "internal_error"
        assert "ValueError: matmul: size 8 is different from 6" in error["message"]
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
    assert closed.value.code == 1011
    assert "failed inside the gateway" in closed.value.reason
    assert counters.errors == 1
    _wait_for_clients(hub, 0)


def test_an_unconvertible_message_on_a_websocket_closes_it_with_1011(gateway):
    client, _, hub, _ = gateway
    with client.websocket_connect("/v1/stream/tracks?frame=ned") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", odd_covariance_tracks())
        error = socket.receive_json()
        assert error["error"] == "unconvertible_message" and "5x5" in error["message"]
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
    assert closed.value.code == 1011


def test_a_websocket_whose_client_leaves_is_not_a_failure(gateway):
    client, _, hub, counters = gateway
    with client.websocket_connect("/v1/stream/tracks?frame=unity"):
        _wait_for_clients(hub, 1)
    _wait_for_clients(hub, 0)
    assert counters.errors == 0


def _wait_for_clients(hub: StreamHub, count: int) -> None:
    deadline = time.monotonic() + 5
    while hub.client_count != count:
        assert time.monotonic() < deadline, f"expected {count} stream clients"
        time.sleep(0.01)
