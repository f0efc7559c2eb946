"""The Python SDK (clients/python) against a real gateway under `fleetsight up`: REST, typed
answers in every convention, the streams, their filters, a refused stream, and a stream that
lives through the gateway being killed and restarted by its supervisor."""

import asyncio
import os
import signal
import subprocess
import sys
import time

import pytest
from fleet_publisher import FleetPublisher, robot_transform
from fleetsight_client import (
    AsyncFleetSightClient,
    Convention,
    FleetSightClient,
    GatewayError,
    StreamOptions,
    StreamRefused,
)
from support import REPO

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def gateway(module_systems):
    system = module_systems.start(supervisor={"services": ["gateway"]})
    system.wait_for(lambda: "gateway" in system.health_pids(), 60, "the gateway up")
    with FleetPublisher(system.router_endpoint) as publisher:
        system.wait_for(lambda: len(system.tracks()) == 3, 30, "the published tracks")
        yield system, publisher


def test_rest_answers_typed(gateway):
    system, _ = gateway
    with FleetSightClient(system.url) as client:
        health = client.health()
        assert any(s.service == "gateway" and s.alive for s in health.services)
        (camera,) = client.cameras()
        assert camera.camera_id == "cam0" and camera.tracks == 3
        tracks = client.tracks(ids=[1, 3])
        assert tracks.count == 2
        (track_set,) = tracks.sets
        assert track_set.frame_id == "world" and track_set.age_ms() < 5000
        by_id = {t.track_id: t for t in track_set.tracks}
        assert set(by_id) == {1, 3}
        expected = robot_transform(3, track_set.seq)
        assert by_id[3].pose.translation_m == pytest.approx(expected.translation_m)
        assert by_id[3].pose.quaternion_xyzw == pytest.approx(expected.rotation_xyzw)
        lookup = client.track(2)
        assert lookup.track.track_id == 2 and lookup.camera_id == "cam0"
        poses = client.poses(class_="rover")
        assert poses.count == 1 and poses.sets[0].poses[0].world is not None


def test_rest_in_another_convention(gateway):
    """mm and scalar-first: the same robot, renamed keys, typed access to either spelling."""
    system, _ = gateway
    convention = Convention(frame="enu", quaternion="wxyz", units="mm")
    with FleetSightClient(system.url, convention=convention) as client:
        lookup = client.track(1)
    pose = lookup.track.pose
    assert pose.translation_m is None and pose.rotation_xyzw is None
    expected = robot_transform(1, lookup.seq)
    assert pose.translation_mm == pytest.approx([1000 * v for v in expected.translation_m])
    assert pose.translation_metres == pytest.approx(expected.translation_m)
    x, y, z, w = expected.rotation_xyzw
    assert pose.rotation_wxyz == pytest.approx([w, x, y, z])
    assert pose.quaternion_xyzw == pytest.approx(expected.rotation_xyzw)


def test_rest_errors_carry_the_gateways_reason(gateway):
    system, _ = gateway
    with FleetSightClient(system.url) as client:
        with pytest.raises(GatewayError) as missing:
            client.track(99)
        assert missing.value.status_code == 404 and "99" in missing.value.message
        with pytest.raises(GatewayError) as bad:
            client.tracks(camera="not/a/camera")
        assert bad.value.status_code == 400 and bad.value.error == "invalid_parameter"


def test_async_streams_filter_and_type(gateway):
    system, _ = gateway

    async def scenario():
        async with AsyncFleetSightClient(system.url) as client:
            assert (await client.health()).services
            tracks, poses = [], []
            async with client.stream_tracks(ids=[2], max_rate_hz=20) as stream:
                async for message in stream:
                    tracks.append(message)
                    if len(tracks) == 3:
                        break
            async with client.stream_poses(camera="cam0") as stream:
                async for message in stream:
                    poses.append(message)
                    break
            return tracks, poses

    tracks, poses = asyncio.run(asyncio.wait_for(scenario(), 30))
    assert all(m.type == "tracks" for m in tracks)
    assert all([t.track_id for t in m.data.tracks] == [2] for m in tracks)
    assert [m.data.seq for m in tracks] == sorted(m.data.seq for m in tracks)
    assert poses[0].type == "poses" and poses[0].data.poses[0].class_name == "rover"


def test_a_bad_stream_parameter_is_refused_not_retried(gateway):
    system, _ = gateway

    async def scenario():
        client = AsyncFleetSightClient(system.url)
        stream = client.stream_tracks(camera="bad/camera", options=StreamOptions(max_retries=5))
        try:
            async for _ in stream:
                pass
        finally:
            await client.aclose()
        return stream

    with pytest.raises(StreamRefused) as refused:
        asyncio.run(asyncio.wait_for(scenario(), 20))
    assert refused.value.code == 1008 and "camera" in refused.value.reason


def test_the_stream_survives_a_gateway_restart(gateway):
    """SIGKILL the gateway; the supervisor restarts it on the same port; the iterator reconnects
    with backoff and goes on with newer frames."""
    system, publisher = gateway
    old_pid = system.health_pids()["gateway"]
    options = StreamOptions(initial_backoff_s=0.1, max_backoff_s=0.5, seed=1)

    async def scenario():
        seqs_before, seqs_after = [], []
        async with AsyncFleetSightClient(system.url) as client:
            stream = client.stream_tracks(options=options)
            async for message in stream:
                if stream.reconnects == 0:
                    seqs_before.append(message.data.seq)
                    if len(seqs_before) == 3:
                        os.kill(old_pid, signal.SIGKILL)
                else:
                    seqs_after.append(message.data.seq)
                    if len(seqs_after) == 3:
                        break
            await stream.aclose()
            return stream, seqs_before, seqs_after

    started = time.monotonic()
    stream, before, after = asyncio.run(asyncio.wait_for(scenario(), 60))
    assert stream.reconnects == 1 and len(before) == 3
    assert min(after) > max(before), (before, after)
    assert stream.failures == 0  # reset by the messages after the reconnect
    new_pid = system.wait_for(lambda: system.health_pids().get("gateway"), 20, "gateway back")
    assert new_pid != old_pid
    assert time.monotonic() - started < 60


def test_the_readme_example_runs(gateway):
    """clients/python/examples/follow_tracks.py, as the README runs it."""
    system, _ = gateway
    example = REPO / "clients" / "python" / "examples" / "follow_tracks.py"
    result = subprocess.run(
        [sys.executable, str(example), "--url", system.url, "--count", "3", "--units", "mm"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.splitlines()
    assert lines[0].startswith(f"gateway {system.url}: ")
    assert sum(line.startswith("cam0 #") for line in lines) == 3
    assert "#1 drone +1000.000" in lines[1] and lines[-1] == "3 messages, 0 reconnects"
