"""The CoppeliaSim bridge as its own process (`python -m fleetsight_coppeliasim`): tracks from a
real gateway under `fleetsight up` (this test publishes them on the router), poses into the
stand-in Remote API server (tests/coppeliasim_server.py), checked against the published robots."""

import math
import subprocess
import sys

import pytest
import yaml
from coppeliasim_server import HANDLE_WORLD, FakeCoppeliaSim
from fleet_publisher import FleetPublisher
from support import free_port

pytestmark = pytest.mark.timeout(120)


def test_the_bridge_moves_the_mapped_objects(module_systems, tmp_path):
    system = module_systems.start(supervisor={"services": ["gateway"]})
    system.wait_for(lambda: "gateway" in system.health_pids(), 60, "the gateway up")
    port = free_port()
    config = tmp_path / "bridge.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "gateway": {"url": system.url, "camera": "cam0"},
                "coppeliasim": {"port": port, "stepping": True},
                "mappings": [
                    {"track_id": 1, "objects": ["/Robot1"]},
                    {"class_name": "rover", "objects": ["/Rover"]},
                ],
            }
        )
    )
    with (
        FakeCoppeliaSim(port, ["/Robot1", "/Rover"]) as scene,
        FleetPublisher(system.router_endpoint),
    ):
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "fleetsight_coppeliasim",
                "--config",
                str(config),
                "--count",
                "10",
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 0, result.stderr[-3000:]
    calls = scene.calls_to("sim.setObjectPose")
    # Tracks 1 (drone) and 2 (rover) of each of 10 sets; track 3 is a drone nobody mapped.
    assert len(calls) == 20 and scene.steps == 10 and not scene.refused
    for call in calls:
        handle, pose, relative = call.args
        assert relative == HANDLE_WORLD
        track_id = 1 if handle == scene.handles["/Robot1"] else 2
        x, y, z, qx, qy, qz, qw = pose
        seq = round(y * 100)
        assert seq >= 1 and y == pytest.approx(seq / 100)  # robot_transform's y = seq / 100 m
        assert [x, z] == pytest.approx([track_id, 0.05])
        half = math.radians(10.0 * track_id) / 2
        assert [qx, qy, qz, qw] == pytest.approx([0, 0, math.sin(half), math.cos(half)])
    robot_seqs = [round(c.args[1][1] * 100) for c in calls if c.args[0] == scene.handles["/Robot1"]]
    assert robot_seqs == sorted(robot_seqs) and len(set(robot_seqs)) == 10
    assert "'poses_set': 20" in result.stdout and "'unmapped': 10" in result.stdout
