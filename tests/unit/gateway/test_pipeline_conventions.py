"""Every convention against the default pipeline's real messages (PnP-FT poses, DeepSORT tracks
with their 8x8 covariances: pipeline_messages.py), over REST and the WebSocket (issue 19: each of
these answered 500 or dropped the socket).

The expected values are written from the conventions' definitions (README, "Gateway API"), axis
by axis, not from the gateway's own matrices.
"""

import itertools
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pipeline_messages import pipeline_messages

from fleetsight.common.geometry import rotation_from_quaternion
from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.settings import FleetSightSettings

# Each axis of the asked frame in FleetSight's (ENU world, FLU bodies): (sign, ENU axis index).
AXES = {
    "enu": ((1, 0), (1, 1), (1, 2)),
    "ned": ((1, 1), (1, 0), (-1, 2)),  # north = ENU y, east = ENU x, down = -ENU z
    "unity": ((-1, 1), (1, 2), (1, 0)),  # Unity x = -ROS y, y = ROS z, z = ROS x
}
# A turn about the world's vertical, seen in the asked frame: NED's z points down, Unity's y up
# but Unity is left-handed; both see a left turn as negative.
YAW_SIGN = {"enu": 1, "ned": -1, "unity": -1}
# The same for pseudo-vectors (angular velocities, small rotations): det(A) A.
HANDEDNESS = {"enu": 1, "ned": 1, "unity": -1}
SCALE = {"m": 1.0, "mm": 1000.0}
CONVENTIONS = list(itertools.product(("enu", "ned", "unity"), ("xyzw", "wxyz"), ("m", "mm")))
NON_NATIVE = [c for c in CONVENTIONS if c != ("enu", "xyzw", "m")]


def query(convention):
    return dict(zip(("frame", "quaternion", "units"), convention, strict=True))


def turned(frame, vector, scale=1.0, pseudo=False):
    sign = HANDEDNESS[frame] if pseudo else 1
    return [sign * s * vector[i] * scale for s, i in AXES[frame]]


def axes_matrix(frame):
    """Rows: the asked frame's axes in ENU coordinates (built from AXES, for the Jacobians)."""
    matrix = np.zeros((3, 3))
    for row, (sign, index) in enumerate(AXES[frame]):
        matrix[row, index] = sign
    return matrix


def deepsort_jacobian(frame, units):
    """(x, y, yaw, z, vx, vy, yaw_rate, vz) -> the same state in the asked frame and units."""
    jacobian = np.zeros((8, 8))
    for block in ((0, 1, 3), (4, 5, 7)):
        jacobian[np.ix_(block, block)] = axes_matrix(frame) * SCALE[units]
    jacobian[2, 2] = jacobian[6, 6] = YAW_SIGN[frame]
    return jacobian


def pose_jacobian(frame, units):
    """(tx, ty, tz, rx, ry, rz) in the world -> the asked frame and units."""
    jacobian = np.zeros((6, 6))
    jacobian[:3, :3] = axes_matrix(frame) * SCALE[units]
    jacobian[3:, 3:] = HANDEDNESS[frame] * axes_matrix(frame)
    return jacobian


def quaternion(transform, order):
    """The transform's rotation as xyzw, from whichever key it has."""
    if order == "xyzw":
        assert "rotation_wxyz" not in transform
        return transform["rotation_xyzw"]
    w, x, y, z = transform["rotation_wxyz"]
    assert "rotation_xyzw" not in transform
    return [x, y, z, w]


def check_world_transform(native, converted, frame, order, units):
    key = "translation_m" if units == "m" else "translation_mm"
    np.testing.assert_allclose(
        converted[key], turned(frame, native["translation_m"], SCALE[units]), atol=1e-9
    )
    original = rotation_from_quaternion(native["rotation_xyzw"])
    rotation = rotation_from_quaternion(quaternion(converted, order))
    forward, up = original[:, 0], original[:, 2]  # the robot's FLU x and z in the world
    if frame == "unity":  # Unity bodies: forward +z, up +y
        body_forward, body_up = rotation[:, 2], rotation[:, 1]
    elif frame == "ned":  # FRD bodies: forward +x, down +z
        body_forward, body_up = rotation[:, 0], -rotation[:, 2]
    else:
        body_forward, body_up = rotation[:, 0], rotation[:, 2]
    np.testing.assert_allclose(body_forward, turned(frame, forward), atol=1e-9)
    np.testing.assert_allclose(body_up, turned(frame, up), atol=1e-9)


def check_world_track(native, converted, convention):
    frame, order, units = convention
    assert {k: v for k, v in converted.items() if k not in ("pose", "velocity", "covariance")} == {
        k: v for k, v in native.items() if k not in ("pose", "velocity", "covariance")
    }
    check_world_transform(native["pose"], converted["pose"], frame, order, units)
    velocity = native["velocity"]
    linear_key = "linear_mps" if units == "m" else "linear_mmps"
    np.testing.assert_allclose(
        converted["velocity"][linear_key],
        turned(frame, velocity["linear_mps"], SCALE[units]),
        atol=1e-9,
    )
    np.testing.assert_allclose(
        converted["velocity"]["angular_radps"],
        turned(frame, velocity["angular_radps"], pseudo=True),
        atol=1e-12,
    )
    sigma = np.asarray(native["covariance"])
    jacobian = deepsort_jacobian(frame, units)
    np.testing.assert_allclose(converted["covariance"], jacobian @ sigma @ jacobian.T, atol=1e-15)


def native_tracks():
    return pipeline_messages().world_tracks.model_dump(mode="json", by_alias=True)["tracks"]


@pytest.fixture
def gateway():
    state, hub = LiveState(), StreamHub()
    messages = pipeline_messages()
    with TestClient(create_app(FleetSightSettings(), state=state, hub=hub)) as client:
        # Filled once the app is up: a camera silent past stale_camera_s is not served as live,
        # and building the app can take seconds on a loaded machine.
        state.put_tracks(messages.world_tracks)
        state.put_poses(messages.poses)
        yield client, state, hub


def test_the_messages_are_the_default_pipelines():
    messages = pipeline_messages()
    tracks = messages.world_tracks
    assert tracks.tracker == "deepsort" and tracks.frame_id == "world" and len(tracks.tracks) >= 2
    assert all(np.shape(t.covariance) == (8, 8) for t in tracks.tracks)
    assert any(t.velocity.angular_radps[2] != 0 for t in tracks.tracks)  # turning robots
    assert messages.poses.solver == "pnp_ft" and messages.poses.poses
    assert all(np.shape(p.covariance) == (6, 6) for p in messages.poses.poses)


@pytest.mark.parametrize("convention", NON_NATIVE, ids="-".join)
def test_rest_tracks_in_every_convention(gateway, convention):
    client, _, _ = gateway
    frame, order, units = convention
    response = client.get("/v1/tracks", params=query(convention))
    assert response.status_code == 200, response.text
    (track_set,) = response.json()["sets"]
    assert track_set["convention"] == {"frame": frame, "quaternion": order, "units": units}
    native = native_tracks()
    assert len(track_set["tracks"]) == len(native)
    for original, converted in zip(native, track_set["tracks"], strict=True):
        check_world_track(original, converted, convention)


@pytest.mark.parametrize("convention", NON_NATIVE, ids="-".join)
def test_rest_one_track_in_every_convention(gateway, convention):
    client, _, _ = gateway
    native = native_tracks()[-1]
    response = client.get(
        f"/v1/tracks/{native['track_id']}",
        params=query(convention),
    )
    assert response.status_code == 200, response.text
    check_world_track(native, response.json()["track"], convention)


@pytest.mark.parametrize("convention", NON_NATIVE, ids="-".join)
def test_websocket_tracks_in_every_convention(gateway, convention):
    client, _, hub = gateway
    parameters = "&".join(f"{k}={v}" for k, v in query(convention).items())
    with client.websocket_connect(f"/v1/stream/tracks?{parameters}") as socket:
        _wait_for_clients(hub, 1)
        client.portal.call(hub.publish, "tracks", pipeline_messages().world_tracks)
        message = socket.receive_json()
    assert message["type"] == "tracks"
    for original, converted in zip(native_tracks(), message["data"]["tracks"], strict=True):
        check_world_track(original, converted, convention)


@pytest.mark.parametrize("convention", NON_NATIVE, ids="-".join)
def test_rest_poses_in_every_convention(gateway, convention):
    client, _, _ = gateway
    frame, order, units = convention
    response = client.get("/v1/poses", params=query(convention))
    assert response.status_code == 200, response.text
    native = pipeline_messages().poses.model_dump(mode="json")["poses"]
    key = "translation_m" if units == "m" else "translation_mm"
    for original, converted in zip(native, response.json()["sets"][0]["poses"], strict=True):
        check_world_transform(original["world"], converted["world"], frame, order, units)
        # The camera-frame pose keeps OpenCV's axes: only units and order.
        np.testing.assert_allclose(
            converted["camera"][key],
            np.asarray(original["camera"]["translation_m"]) * SCALE[units],
            atol=1e-9,
        )
        np.testing.assert_allclose(
            quaternion(converted["camera"], order), original["camera"]["rotation_xyzw"], atol=1e-9
        )
        jacobian = pose_jacobian(frame, units)
        sigma = np.asarray(original["covariance"])
        np.testing.assert_allclose(
            converted["covariance"], jacobian @ sigma @ jacobian.T, atol=1e-15
        )


@pytest.mark.parametrize("convention", NON_NATIVE, ids="-".join)
def test_image_space_tracks_pass_unchanged(gateway, convention):
    """tracker.input: detections (DeepSORT on boxes): pixels have no frame or metres."""
    client, state, _ = gateway
    image_tracks = pipeline_messages().image_tracks
    state.put_tracks(image_tracks)
    response = client.get("/v1/tracks", params=query(convention))
    assert response.status_code == 200, response.text
    (track_set,) = response.json()["sets"]
    assert track_set["frame_id"] == "image"
    assert track_set["tracks"] == image_tracks.model_dump(mode="json")["tracks"]


def test_the_native_convention_is_the_published_message(gateway):
    client, _, _ = gateway
    (track_set,) = client.get("/v1/tracks").json()["sets"]
    assert "convention" not in track_set
    assert track_set == pipeline_messages().world_tracks.model_dump(mode="json", by_alias=True)


def _wait_for_clients(hub: StreamHub, count: int) -> None:
    deadline = time.monotonic() + 5
    while hub.client_count != count:
        assert time.monotonic() < deadline, f"expected {count} stream clients"
        time.sleep(0.01)
