"""The SDK's typed calls of the newer endpoints (cameras/{id}, robots, track history, poses/at,
metrics), its partial streams (``fields=``) and the gateway's tokens, against a real gateway under
`fleetsight up` started with a read and an admin token and an editable robot registry."""

import asyncio
import time

import pytest
from fleet_publisher import FleetPublisher, robot_transform
from fleetsight_client import (
    AsyncFleetSightClient,
    AuthenticationError,
    FleetSightClient,
    GatewayError,
    PartialTrack,
    StreamOptions,
    StreamRefused,
)

pytestmark = pytest.mark.timeout(120)

READ, ADMIN = "read-token-h17", "admin-token-h17"


@pytest.fixture(scope="module")
def gateway(module_systems, tmp_path_factory):
    registry = tmp_path_factory.mktemp("registry") / "robots.json"
    system = module_systems.start(
        supervisor={"services": ["gateway"]},
        gateway={"read_tokens": [READ], "admin_tokens": [ADMIN], "history_s": 60.0},
        pose={"registry_file": str(registry)},
    )
    system.wait_for(lambda: "gateway" in system.health_pids(), 60, "the gateway up")
    with FleetPublisher(system.router_endpoint) as publisher:
        with FleetSightClient(system.url, token=READ) as client:
            system.wait_for(lambda: client.tracks().count == 3, 30, "the published tracks")
        yield system, publisher, registry


def test_typed_resources(gateway):
    system, _, _ = gateway
    with FleetSightClient(system.url, token=READ) as client:
        camera = client.camera("cam0")
        assert camera.camera_id == "cam0" and camera.source == "synthetic"
        assert camera.stale is False and camera.age_ms is not None and camera.tracks == 3
        if camera.intrinsics is not None:
            assert camera.K is not None and camera.K[0][0] == camera.intrinsics.fx
        with pytest.raises(GatewayError) as unknown:
            client.camera("cam9")
        assert unknown.value.status_code == 404 and "cam0" in unknown.value.message

        robots = client.robots()
        assert robots.editable and robots.robots and robots.detector.model
        first = robots.robots[0]
        detail = client.robot(first.name)
        assert detail.robot["name"] == first.name and detail.detector.knows_this_type is not None

        time.sleep(0.3)  # a few more sets in the history
        history = client.track_history(2, since=-30)
        assert history.track_id == 2 and history.count == len(history.samples) >= 2
        assert history.history_s == 60.0
        captures = [s.capture_ns for s in history.samples]
        assert captures == sorted(captures)
        assert all(s.pose is not None and s.pose.translation_m[0] == 2.0 for s in history.samples)

        at = client.poses_at(-0.2)
        assert sorted(r.track_id for r in at.robots) == [1, 2, 3]
        robot = next(r for r in at.robots if r.track_id == 3)
        assert robot.pose.translation_metres[0] == pytest.approx(3.0)
        assert robot.age_ms == pytest.approx(200.0, abs=50) and robot.before_ms >= 0
        expected_z = robot_transform(3, 1).rotation_xyzw[2]  # the yaw does not change with seq
        assert robot.pose.quaternion_xyzw[2] == pytest.approx(expected_z)

        metrics = client.metrics()
        assert "# TYPE" in metrics and "fleetsight_" in metrics


def test_the_async_client_has_the_same_calls(gateway):
    system, _, _ = gateway

    async def scenario():
        async with AsyncFleetSightClient(system.url, token=READ) as client:
            return (
                await client.camera("cam0"),
                await client.robots(),
                await client.track_history(1, since=-30),
                await client.poses_at(-0.2, class_="rover"),
                await client.metrics(),
            )

    camera, robots, history, at, metrics = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert camera.camera_id == "cam0" and robots.robots
    assert history.count >= 1 and {s.class_name for s in history.samples} == {"drone"}
    assert [r.track_id for r in at.robots] == [2]
    assert "fleetsight_" in metrics


def test_a_stream_with_fields_yields_partial_tracks(gateway):
    system, _, _ = gateway

    async def scenario():
        async with AsyncFleetSightClient(system.url, token=READ) as client:
            async with client.stream_tracks(fields=["track_id", "pose"]) as stream:
                async for message in stream:
                    return message

    message = asyncio.run(asyncio.wait_for(scenario(), 20))
    assert message.type == "tracks" and message.age_ms is not None
    tracks = message.data.tracks
    assert all(isinstance(t, PartialTrack) for t in tracks)
    assert sorted(t.track_id for t in tracks) == [1, 2, 3]
    assert all(t.pose is not None and t.state is None and t.hits is None for t in tracks)
    assert message.data.camera_id == "cam0" and message.data.frame_id == "world"


def test_an_unknown_field_is_refused_with_the_list(gateway):
    system, _, _ = gateway

    async def scenario():
        async with AsyncFleetSightClient(system.url, token=READ) as client:
            async for _ in client.stream_poses(fields=["nonsense"]):
                pass

    with pytest.raises(StreamRefused) as refused:
        asyncio.run(asyncio.wait_for(scenario(), 20))
    assert refused.value.code == 1008 and "nonsense" in refused.value.reason


def test_tokens(gateway):
    """No token: REST 401, stream closed 4401; the read token reads; PUT needs admin."""
    system, _, registry = gateway
    with FleetSightClient(system.url) as anonymous:
        assert anonymous.health().status  # /v1/health is open
        with pytest.raises(AuthenticationError) as refused:
            anonymous.tracks()
        assert refused.value.status_code == 401
        with pytest.raises(AuthenticationError):
            anonymous.metrics()

    async def stream_without_token():
        async with AsyncFleetSightClient(system.url) as client:
            async for _ in client.stream_tracks(options=StreamOptions(max_retries=3)):
                pass

    with pytest.raises(StreamRefused) as closed:
        asyncio.run(asyncio.wait_for(stream_without_token(), 20))
    assert closed.value.code == 4401

    with FleetSightClient(system.url, token=READ) as reader:
        assert reader.tracks().count == 3
        types = reader.robots().robots
        body = reader.robot(types[0].name).robot
        # a new type takes the next class id (the gateway keeps the ids stable)
        body = {**body, "name": "h17_rover", "class_id": max(t.class_id for t in types) + 1}
        with pytest.raises(AuthenticationError) as forbidden:
            reader.put_robot("h17_rover", body)
        assert forbidden.value.status_code == 403
        assert not registry.exists()
        put = reader.put_robot("h17_rover", body, token=ADMIN)
        assert put.created and put.robot.name == "h17_rover"
        assert put.detector.knows_this_type is False
        assert "h17_rover" in {r.name for r in reader.robots().robots}
    assert "h17_rover" in registry.read_text()
    with FleetSightClient(system.url, token=ADMIN) as admin:
        again = admin.put_robot("h17_rover", body)
    assert again.created is False and again.robot.class_id == put.robot.class_id
