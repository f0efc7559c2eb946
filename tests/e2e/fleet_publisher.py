"""A test-side publisher of TrackSets and PoseSets on a real Zenoh router: plays the tracker and
the pose service for the clients' system tests (the SDK, the CoppeliaSim bridge), so the robots'
world poses are known exactly."""

from __future__ import annotations

import math
import threading
import time

from fleetsight.common.codec import encode_message
from fleetsight.common.settings import ZenohSettings
from fleetsight.common.zenoh_session import open_session
from fleetsight.proto import keys
from fleetsight.proto.messages import Pose, PoseSet, Track, TrackSet, Transform


def robot_transform(track_id: int, seq: int) -> Transform:
    """Robot ``track_id``'s world pose at frame ``seq``: x = id, y = seq / 100 m, a yaw of
    (10 * id) degrees, 0.05 m above the floor."""
    yaw = math.radians(10.0 * track_id)
    return Transform(
        translation_m=[float(track_id), seq / 100.0, 0.05],
        rotation_xyzw=[0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)],
    )


def track_set(seq: int, track_ids: tuple[int, ...], camera: str = "cam0") -> TrackSet:
    tracks = [
        Track(
            track_id=track_id,
            class_id=track_id % 2,
            class_name="rover" if track_id % 2 == 0 else "drone",
            state="confirmed",
            pose=robot_transform(track_id, seq),
            age=seq,
            hits=seq,
            time_since_update=0,
        )
        for track_id in track_ids
    ]
    return TrackSet(
        camera_id=camera,
        seq=seq,
        capture_ns=time.time_ns(),
        tracker="test",
        frame_id="world",
        tracks=tracks,
    )


def pose_set(seq: int, camera: str = "cam0") -> PoseSet:
    pose = Pose(
        detection_index=0,
        class_id=0,
        class_name="rover",
        score=0.9,
        camera=Transform(translation_m=[0.1, 0.2, 2.0], rotation_xyzw=[1.0, 0.0, 0.0, 0.0]),
        world=robot_transform(2, seq),
    )
    return PoseSet(
        camera_id=camera, seq=seq, capture_ns=time.time_ns(), solver="test", poses=[pose]
    )


class FleetPublisher:
    """Publishes one TrackSet and one PoseSet every ``period_s`` until stopped."""

    def __init__(self, router: str, track_ids: tuple[int, ...] = (1, 2, 3), period_s: float = 0.05):
        self.session = open_session(ZenohSettings(connect=[router]))
        self.track_ids = track_ids
        self.period_s = period_s
        self.seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> FleetPublisher:
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.session.close()

    def _run(self) -> None:
        tracks_key, poses_key = keys.data_key("cam0", "tracks"), keys.data_key("cam0", "poses")
        while not self._stop.wait(self.period_s):
            self.seq += 1
            self.session.put(tracks_key, encode_message(track_set(self.seq, self.track_ids)))
            self.session.put(poses_key, encode_message(pose_set(self.seq)))
