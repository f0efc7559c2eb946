"""The CoppeliaSim bridge against the stand-in Remote API server (tests/coppeliasim_server.py):
the real coppeliasim_zmqremoteapi_client talks to it, so the protocol is the library's; the
server refuses malformed requests as CoppeliaSim does; the bridge's frame conversion, mapping by
id and by class, stepping, and its config's refusals."""

import math
import time

import cbor2
import pytest
import zmq
from coppeliasim_server import HANDLE_WORLD, FakeCoppeliaSim
from coppeliasim_zmqremoteapi_client import RemoteAPIClient
from fleetsight_client import TrackSet
from fleetsight_coppeliasim import BridgeError, BridgeSettings, CoppeliaSimBridge
from fleetsight_coppeliasim.frames import rotate, scene_pose
from pydantic import ValidationError
from support import free_port

pytestmark = pytest.mark.timeout(30)
SCENE = ["/Robot1", "/RoverA", "/RoverB", "/Floor"]


@pytest.fixture
def coppeliasim():
    with FakeCoppeliaSim(free_port(), SCENE) as server:
        yield server


def settings(port, **over):
    data = {
        "coppeliasim": {"port": port},
        "mappings": [
            {"track_id": 1, "objects": ["/Robot1"]},
            {"class_name": "rover", "objects": ["/RoverA", "/RoverB"]},
        ],
    }
    data.update(over)
    return BridgeSettings.model_validate(data)


def track(track_id, class_name, xyz, q=(0.0, 0.0, 0.0, 1.0), state="confirmed"):
    return {
        "track_id": track_id,
        "class_id": 0,
        "class_name": class_name,
        "state": state,
        "pose": {"translation_m": list(xyz), "rotation_xyzw": list(q)},
        "age": 1,
        "hits": 1,
        "time_since_update": 0,
    }


def track_set(*tracks, frame_id="world", seq=1):
    return TrackSet.model_validate(
        {
            "camera_id": "cam0",
            "seq": seq,
            "capture_ns": 1,
            "tracker": "t",
            "frame_id": frame_id,
            "tracks": list(tracks),
        }
    )


def test_the_real_client_library_drives_the_stand_in(coppeliasim):
    client = RemoteAPIClient("127.0.0.1", coppeliasim.port)
    sim = client.require("sim")
    handle = sim.getObject("/RoverA")
    sim.setObjectPose(handle, [1, 2, 3, 0, 0, 0, 1], sim.handle_world)
    assert sim.getObjectPose(handle) == [1, 2, 3, 0, 0, 0, 1]
    assert sim.handle_world == HANDLE_WORLD
    with pytest.raises(Exception, match="object does not exist: /Nope"):
        sim.getObject("/Nope")
    with pytest.raises(Exception, match="argument #2 is not a table of 7 numbers"):
        sim.setObjectPose(handle, [1, 2, 3, 0, 0, 1], sim.handle_world)
    with pytest.raises(Exception, match="argument #2 is not a table of 7 numbers"):
        sim.setObjectPose(handle, [math.nan, 2, 3, 0, 0, 0, 1], sim.handle_world)
    with pytest.raises(Exception, match="argument #3: object 999 does not exist"):
        sim.setObjectPose(handle, [1, 2, 3, 0, 0, 0, 1], 999)
    with pytest.raises(Exception, match="not in stepping mode"):
        sim.step()
    first = coppeliasim.calls[0]
    assert first.func == "zmqRemoteApi.require" and first.args == ["sim"]
    assert [c.func for c in coppeliasim.calls[1:3]] == ["zmqRemoteApi.info", "sim.getObject"]


@pytest.mark.parametrize(
    "request_, refusal",
    [
        (b"\xff\x00garbage", "undecodable request"),
        ({"func": "sim.step", "args": [], "argsL": 0, "uuid": "u1"}, "unsupported protocol"),
        (
            {"func": "sim.step", "args": [], "argsL": 0, "uuid": "u2", "ver": 1, "lang": "python"},
            "unsupported protocol version 1",
        ),
        (
            {"func": "sim.step", "args": [], "uuid": "u3", "ver": 2, "lang": "python"},
            "'argsL' missing",
        ),
        (
            {
                "func": "sim.getObject",
                "args": ["/Floor"],
                "argsL": 2,
                "uuid": "u4",
                "ver": 2,
                "lang": "python",
            },
            "argsL 2 but 1 arguments",
        ),
        (
            {
                "func": "sim.noSuchThing",
                "args": [],
                "argsL": 0,
                "uuid": "u5",
                "ver": 2,
                "lang": "python",
            },
            "function 'sim.noSuchThing' not found",
        ),
        ([1, 2], "request is not a map"),
    ],
)
def test_malformed_requests_are_refused_with_a_reason(coppeliasim, request_, refusal):
    context = zmq.Context()
    socket = context.socket(zmq.REQ)
    socket.connect(f"tcp://127.0.0.1:{coppeliasim.port}")
    try:
        socket.send(request_ if isinstance(request_, bytes) else cbor2.dumps(request_))
        assert socket.poll(5000), "no answer"
        reply = cbor2.loads(socket.recv())
    finally:
        socket.close(linger=0)
        context.term()
    assert set(reply) == {"err"} and refusal in reply["err"]
    assert coppeliasim.refused and refusal in coppeliasim.refused[-1]


def test_the_bridge_sets_poses_by_id_and_by_class_in_the_scene_frame(coppeliasim):
    yaw = math.radians(30)
    q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    placement = {"position_m": [10.0, 0.0, 0.5], "rotation_xyzw": [0.0, 0.0, 1.0, 0.0]}
    bridge = CoppeliaSimBridge(settings(coppeliasim.port, world=placement))
    bridge.connect()
    first = track_set(
        track(1, "drone", (1, 2, 0.1), q),
        track(7, "rover", (3, 0, 0)),
        track(8, "rover", (4, 0, 0)),
        track(9, "rover", (5, 0, 0)),
        track(2, "drone", (0, 0, 0)),
        track(3, "rover", (0, 0, 0), state="lost"),
    )
    assert bridge.apply(first) == 3
    # FleetSight's world turned 180 degrees about z and moved 10 m along x: (1, 2) -> (9, -2).
    x, y, z, *rotation = coppeliasim.pose_of("/Robot1")
    assert [x, y, z] == pytest.approx([9.0, -2.0, 0.6])
    expected_yaw = yaw + math.pi
    assert rotation == pytest.approx(
        [0.0, 0.0, math.sin(expected_yaw / 2), math.cos(expected_yaw / 2)], abs=1e-9
    ) or rotation == pytest.approx(
        [0.0, 0.0, -math.sin(expected_yaw / 2), -math.cos(expected_yaw / 2)], abs=1e-9
    )
    assert coppeliasim.pose_of("/RoverA")[:3] == pytest.approx([7.0, 0.0, 0.5])
    assert coppeliasim.pose_of("/RoverB")[:3] == pytest.approx([6.0, 0.0, 0.5])
    assert bridge.counts["unmapped"] == 2 and bridge.counts["state_lost"] == 1
    assert all(c.args[2] == HANDLE_WORLD for c in coppeliasim.calls_to("sim.setObjectPose"))
    # Rover 7 leaves: its object goes to rover 9, rover 8 keeps its own.
    bridge.apply(track_set(track(8, "rover", (4, 1, 0)), track(9, "rover", (5, 1, 0)), seq=2))
    assert coppeliasim.pose_of("/RoverA")[:3] == pytest.approx([5.0, -1.0, 0.5])
    assert coppeliasim.pose_of("/RoverB")[:3] == pytest.approx([6.0, -1.0, 0.5])
    assert bridge.apply(track_set(track(1, "drone", (0, 0, 0)), frame_id="camera")) == 0
    assert bridge.counts["not_world_frame"] == 1
    bridge.close()


def test_stepping_mode_steps_once_per_set_and_parent_frames(coppeliasim):
    bridge = CoppeliaSimBridge(
        settings(
            coppeliasim.port,
            coppeliasim={"port": coppeliasim.port, "stepping": True, "start_simulation": True},
            world={"parent": "/Floor"},
        )
    )
    bridge.connect()
    assert coppeliasim.stepping and coppeliasim.running
    for seq in (1, 2, 3):
        bridge.apply(track_set(track(1, "drone", (seq, 0, 0)), seq=seq))
    assert coppeliasim.steps == 3
    calls = coppeliasim.calls_to("sim.setObjectPose")
    assert {c.args[2] for c in calls} == {coppeliasim.handles["/Floor"]}
    bridge.close()


def test_a_missing_scene_object_is_named(coppeliasim):
    bad = settings(coppeliasim.port, mappings=[{"track_id": 1, "objects": ["/Ghost"]}])
    with pytest.raises(BridgeError, match="'/Ghost'.*object does not exist"):
        CoppeliaSimBridge(bad).connect()


@pytest.mark.parametrize(
    "mappings, message",
    [
        ([{"track_id": 1, "class_name": "rover", "objects": ["/A"]}], "exactly one of"),
        ([{"objects": ["/A"]}], "exactly one of"),
        ([{"track_id": 1, "objects": ["/A", "/B"]}], "maps to one object"),
        ([{"track_id": 1, "objects": ["/A"]}, {"class_name": "r", "objects": ["/A"]}], "repeated"),
        ([{"track_id": 1, "objects": ["/A"], "colour": "red"}], "Extra inputs are not permitted"),
        ([], "at least 1"),
    ],
)
def test_bad_configs_are_refused(mappings, message):
    with pytest.raises(ValidationError, match=message):
        BridgeSettings.model_validate({"mappings": mappings})


def test_frame_helpers():
    assert rotate((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)), (1, 0, 0)) == pytest.approx((0, 1, 0))
    # A model whose forward is +y: body rotation of +90 degrees about z, world identity.
    pose = scene_pose(
        [0, 0, 0], [0, 0, 0, 1], [1, 2, 3], [0, 0, 0, 1], [0, 0, 0.7071068, 0.7071068]
    )
    assert pose == pytest.approx([1, 2, 3, 0, 0, 0.7071068, 0.7071068], abs=1e-6)


def test_a_refused_call_is_counted_and_a_silent_coppeliasim_is_an_error(coppeliasim):
    """An object deleted from the scene mid-run: counted, the others still move. A CoppeliaSim
    that stops answering: BridgeError within timeout_s, not a hang."""
    endpoint = {"port": coppeliasim.port, "timeout_s": 0.5}
    bridge = CoppeliaSimBridge(settings(coppeliasim.port, coppeliasim=endpoint))
    bridge.connect()
    del coppeliasim.handles["/Robot1"]
    assert bridge.apply(track_set(track(1, "d", (1, 0, 0)), track(7, "rover", (2, 0, 0)))) == 1
    assert bridge.counts["refused_by_coppeliasim"] == 1
    assert coppeliasim.pose_of("/RoverA")[:3] == pytest.approx([2, 0, 0])
    coppeliasim.hung.set()
    started = time.monotonic()
    with pytest.raises(BridgeError, match="did not answer within 0.5 s"):
        bridge.apply(track_set(track(7, "rover", (3, 0, 0))))
    assert time.monotonic() - started < 3
    bridge.close()


def test_the_example_config_loads_and_a_bad_one_exits_2(tmp_path, capsys):
    from fleetsight_coppeliasim.__main__ import main
    from fleetsight_coppeliasim.settings import load_settings
    from support import REPO

    example = load_settings(REPO / "clients" / "coppeliasim" / "bridge.example.yaml")
    assert [m.objects for m in example.mappings] == [["/Robot1"], ["/RoverA", "/RoverB"]]
    bad = tmp_path / "bad.yaml"
    bad.write_text("mappings: [{track_id: 1, objects: [/A]}]\ncoppeliasim: {prot: 1}\n")
    assert main(["--config", str(bad)]) == 2
    assert "coppeliasim.prot" in capsys.readouterr().err
