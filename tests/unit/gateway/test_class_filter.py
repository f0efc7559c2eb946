"""`class` names a known robot class or is a 400 naming the known ones, like any other bad
parameter (issue 19: `?class=banana` answered 200 with nothing)."""

import time

import pytest
from fastapi.testclient import TestClient
from pipeline_messages import pipeline_messages
from starlette.websockets import WebSocketDisconnect

from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.robots import load_registry
from fleetsight.settings import FleetSightSettings

REGISTRY_CHOICES = ", ".join(f"{r.class_id} {r.name}" for r in load_registry().robot_types)


def gateway(settings: FleetSightSettings, *, with_messages: bool = True):
    state, hub = LiveState(), StreamHub()
    client = TestClient(create_app(settings, state=state, hub=hub))
    if with_messages:  # after the app is built, so the camera is not already stale
        state.put_tracks(pipeline_messages().world_tracks)
        state.put_poses(pipeline_messages().poses)
    return client, state, hub


@pytest.fixture
def default_gateway():
    client, state, hub = gateway(FleetSightSettings())
    with client:
        yield client, state, hub


@pytest.mark.parametrize("path", ["/v1/tracks", "/v1/poses"])
@pytest.mark.parametrize(
    "value, what", [("banana", "'banana' is not a robot class"), ("9", "9 is not a robot class id")]
)
def test_an_unknown_class_is_a_400_with_the_registrys_classes(default_gateway, path, value, what):
    client, _, _ = default_gateway
    response = client.get(path, params={"class": value})
    assert response.status_code == 400
    body = response.json()
    assert body["error"] == "invalid_parameter"
    assert body["message"] == f"class: {what}; classes: {REGISTRY_CHOICES}"
    assert body["problems"][0]["parameter"] == "class"


@pytest.mark.parametrize("path, key", [("/v1/tracks", "tracks"), ("/v1/poses", "poses")])
def test_a_registry_class_filters_by_name_or_id(default_gateway, path, key):
    client, _, _ = default_gateway
    everything = [item for s in client.get(path).json()["sets"] for item in s[key]]
    name, class_id = everything[0]["class_name"], everything[0]["class_id"]
    for value in (name, str(class_id)):
        kept = [
            item
            for s in client.get(path, params={"class": value}).json()["sets"]
            for item in s[key]
        ]
        assert kept == [item for item in everything if item["class_id"] == class_id]
    # A registry class absent from the frame is a valid filter with nothing in it.
    absent = next(
        r
        for r in load_registry().robot_types
        if r.class_id not in {i["class_id"] for i in everything}
    )
    assert client.get(path, params={"class": absent.name}).json()["count"] == 0


@pytest.mark.parametrize("stream", ["tracks", "poses"])
def test_an_unknown_class_on_a_websocket_is_an_error_and_close_1008(default_gateway, stream):
    client, _, _ = default_gateway
    with client.websocket_connect(f"/v1/stream/{stream}?class=banana") as socket:
        error = socket.receive_json()
        assert error == {
            "type": "error",
            "error": "invalid_parameter",
            "message": f"class: 'banana' is not a robot class; classes: {REGISTRY_CHOICES}",
        }
        with pytest.raises(WebSocketDisconnect) as closed:
            socket.receive_json()
    assert closed.value.code == 1008


def test_a_websocket_class_filter_keeps_that_class(default_gateway):
    client, _, hub = default_gateway
    tracks = pipeline_messages().world_tracks
    wanted = tracks.tracks[0].class_name
    with client.websocket_connect(f"/v1/stream/tracks?class={wanted}") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", tracks)
        kept = socket.receive_json()["data"]["tracks"]
    assert kept and {t["class_name"] for t in kept} == {wanted}
    assert len(kept) == sum(t.class_name == wanted for t in tracks.tracks)


def test_the_colour_blob_detector_has_its_one_class():
    settings = FleetSightSettings.model_validate({"detector": {"model": {"type": "colour_blob"}}})
    client, _, _ = gateway(settings, with_messages=False)
    with client:
        assert client.get("/v1/tracks", params={"class": "robot"}).status_code == 200
        refused = client.get("/v1/tracks", params={"class": "mecanum_arm"})
    assert refused.status_code == 400
    assert (
        refused.json()["message"] == "class: 'mecanum_arm' is not a robot class; classes: 0 robot"
    )


def test_a_model_trained_elsewhere_knows_the_classes_seen_so_far():
    """backend ultralytics_onnx: the classes are inside the model file, which the gateway does not
    open; the ones seen in tracks and poses are the choices."""
    settings = FleetSightSettings.model_validate(
        {"detector": {"model": {"type": "network", "backend": "ultralytics_onnx"}}}
    )
    client, state, _ = gateway(settings, with_messages=False)
    with client:
        before = client.get("/v1/tracks", params={"class": "mecanum_arm"})
        assert before.status_code == 400
        assert before.json()["message"] == (
            "class: 'mecanum_arm' is not a robot class seen in any track or pose (the detector's "
            "model names its own classes); seen so far: none yet"
        )
        state.put_tracks(pipeline_messages().world_tracks)
        assert client.get("/v1/tracks", params={"class": "mecanum_arm"}).status_code == 200
        assert "seen so far: 0 mecanum_arm" in client.get("/v1/tracks", params={"class": "x"}).text


def _wait_for_clients(hub: StreamHub, count: int) -> None:
    deadline = time.monotonic() + 5
    while hub.client_count != count:
        assert time.monotonic() < deadline, f"expected {count} stream clients"
        time.sleep(0.01)
