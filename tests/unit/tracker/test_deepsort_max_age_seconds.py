"""World space keeps a track without poses for world.max_age_s seconds (issue 13, arena fast): a
robot that drives out of the camera's view and comes back seconds later keeps its ID, at 30 fps
and at 3 fps alike; a track silent for longer is deleted."""

import numpy as np
import pytest

from fleetsight.common.geometry import quaternion_from_yaw
from fleetsight.proto.messages import Pose, Transform
from fleetsight.tracker.deepsort.observation import Observation
from fleetsight.tracker.deepsort.settings import DeepSortSettings, WorldSpaceSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker
from fleetsight.tracker.state_io import load_state, save_state


def _robot(x: float, y: float, yaw: float) -> Observation:
    world = Transform(translation_m=[x, y, 0.0], rotation_xyzw=quaternion_from_yaw(yaw))
    pose = Pose(
        detection_index=0, class_id=0, class_name="robot", score=0.9, camera=world, world=world
    )
    return Observation.from_pose(pose)


def _out_and_back(fps: float, away_s: float) -> list[list[Observation]]:
    """A robot driving +x at 1.5 m/s to the view's edge (x = 1 m), unseen for away_s seconds
    (it turns round out there), then seen again driving back in from the edge."""
    frames: list[list[Observation]] = []
    step = 1.5 / fps
    for k in range(int(1.0 / step) + 1):
        frames.append([_robot(k * step, 0.2, 0.0)])
    frames += [[] for _ in range(int(round(away_s * fps)))]
    for k in range(int(0.8 / step)):
        frames.append([_robot(1.0 - k * step, 0.25, np.pi)])
    return frames


def _ids(settings: DeepSortSettings, frames: list[list[Observation]], fps: float) -> set[int]:
    tracker = DeepSortTracker(settings)
    ids = set()
    for number, frame in enumerate(frames):
        for track in tracker.step(number, number / fps, frame).tracks:
            if track.state == "confirmed" and track.time_since_update == 0:
                ids.add(track.track_id)
    return ids


def _world(max_age_s: float | None) -> DeepSortSettings:
    return DeepSortSettings(state_space="world", world=WorldSpaceSettings(max_age_s=max_age_s))


@pytest.mark.parametrize("fps", [30.0, 3.0])
def test_a_robot_back_in_view_after_three_seconds_keeps_its_id(fps):
    frames = _out_and_back(fps, away_s=3.0)
    assert _ids(_world(5.0), frames, fps) == {1}


def test_an_age_in_frames_loses_it_at_30_fps():
    # max_age 30 frames is 1 s at 30 fps: the track is gone before the robot is back.
    assert len(_ids(_world(None), _out_and_back(30.0, away_s=3.0), 30.0)) == 2


@pytest.mark.parametrize("fps", [30.0, 3.0])
def test_a_track_silent_for_longer_than_max_age_s_is_deleted(fps):
    tracker = DeepSortTracker(_world(2.0))
    frames = [[_robot(0.3 * k / fps, 0.0, 0.0)] for k in range(6)]
    for number, frame in enumerate(frames):
        tracker.step(number, number / fps, frame)
    assert [t.track_id for t in tracker.tracks] == [1]
    number = len(frames)
    while tracker.tracks:
        tracker.step(number, number / fps, [])
        number += 1
    silent_s = (number - len(frames)) / fps
    assert 2.0 < silent_s <= 2.0 + 1.5 / fps


def test_the_silent_time_survives_a_restart(tmp_path):
    settings = _world(2.0)
    tracker = DeepSortTracker(settings)
    for number, frame in enumerate(_out_and_back(30.0, away_s=1.0)[:40]):
        tracker.step(number, number / 30.0, frame)
    lost_s = tracker.tracks[0].lost_s
    assert lost_s > 0.1
    save_state(tracker, tmp_path / "state.json")
    assert load_state(tmp_path / "state.json", settings).tracks[0].lost_s == pytest.approx(lost_s)
