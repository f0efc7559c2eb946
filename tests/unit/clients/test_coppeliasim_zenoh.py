"""The CoppeliaSim bridge's Zenoh source (source: zenoh): TrackSets published on a real loopback
Zenoh router move the stand-in CoppeliaSim's objects; bad samples are counted and skipped."""

import asyncio
import json
import math
import threading

import pytest
from coppeliasim_server import FakeCoppeliaSim
from fleetsight_coppeliasim import BridgeSettings, CoppeliaSimBridge
from fleetsight_coppeliasim.zenoh_source import decode_track_set, tracks_key
from support import free_port

from fleetsight.common.codec import encode_message
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto.messages import Track, TrackSet, Transform

pytestmark = pytest.mark.timeout(30)


def wire_set(seq: int, camera: str = "cam0") -> TrackSet:
    """The tracker's message: robot 1 at x = seq / 10 m, yaw 90 degrees."""
    yaw = math.pi / 2
    return TrackSet(
        camera_id=camera,
        seq=seq,
        capture_ns=seq,
        tracker="test",
        frame_id="world",
        tracks=[
            Track(
                track_id=1,
                class_id=0,
                class_name="drone",
                state="confirmed",
                pose=Transform(
                    translation_m=[seq / 10.0, 1.0, 0.2],
                    rotation_xyzw=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)],
                ),
                age=seq,
                hits=seq,
                time_since_update=0,
            )
        ],
    )


class Publisher:
    """A client session publishing, every 20 ms: junk, a set of the wrong camera on cam0's key,
    then a good set; until stopped."""

    def __init__(self, endpoint: str) -> None:
        self.session = open_session(ZenohSettings(connect=[endpoint]))
        self.seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        key = tracks_key("cam0")
        while not self._stop.wait(0.02):
            self.seq += 1
            self.session.put(key, b"{not json")
            self.session.put(key, encode_message(wire_set(self.seq, camera="cam1")))
            self.session.put(key, encode_message(wire_set(self.seq)))

    def __enter__(self) -> "Publisher":
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.session.close()


@pytest.fixture
def router():
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    session = open_session(ZenohSettings(mode="router", listen=[endpoint], connect=[]))
    yield endpoint
    session.close()


def test_zenoh_tracks_move_the_scene(router):
    with FakeCoppeliaSim(free_port(), ["/Robot1"]) as coppeliasim, Publisher(router):
        bridge = CoppeliaSimBridge(
            BridgeSettings.model_validate(
                {
                    "source": "zenoh",
                    "zenoh": {"connect": [router], "camera": "cam0"},
                    "coppeliasim": {"port": coppeliasim.port, "stepping": True},
                    "mappings": [{"track_id": 1, "objects": ["/Robot1"]}],
                }
            )
        )
        try:
            asyncio.run(asyncio.wait_for(bridge.run(count=5), 20))
        finally:
            bridge.close()
        poses = [c.args[1] for c in coppeliasim.calls_to("sim.setObjectPose")]
    assert bridge.counts["sets_applied"] == 5 and len(poses) == 5
    assert len(coppeliasim.calls_to("sim.step")) == 5
    xs = [p[0] for p in poses]
    assert xs == sorted(xs) and len(set(xs)) == 5  # newer sets, in order
    for x, y, z, qx, qy, qz, qw in poses:
        assert (y, z) == pytest.approx((1.0, 0.2)) and round(x * 10) == pytest.approx(x * 10)
        assert [qx, qy, abs(qz), abs(qw)] == pytest.approx([0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    # every junk sample and every wrong-camera set before the fifth good one was refused
    assert bridge.counts["undecodable"] >= 2 * 5 - 1


def test_decode_names_what_is_wrong():
    good = encode_message(wire_set(3))
    assert decode_track_set("fleetsight/cam0/tracks", good).tracks[0].track_id == 1
    with pytest.raises(ValueError, match="not a TrackSet"):
        decode_track_set("fleetsight/cam0/tracks", b"[1, 2]")
    missing = json.loads(good)
    del missing["tracker"]
    with pytest.raises(ValueError, match="tracker"):
        decode_track_set("fleetsight/cam0/tracks", json.dumps(missing).encode())
    with pytest.raises(ValueError, match="camera 'cam0' on 'fleetsight/cam7/tracks'"):
        decode_track_set("fleetsight/cam7/tracks", good)
    with pytest.raises(ValueError, match="not a tracks key"):
        decode_track_set("fleetsight/cam0/poses", good)
    assert tracks_key(None) == "fleetsight/*/tracks"
