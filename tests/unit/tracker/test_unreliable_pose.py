"""A pose flagged `unreliable` gives the tracker its position, never its orientation."""

import math

import numpy as np
import pytest

from fleetsight.common.geometry import quaternion_from_yaw, yaw_from_quaternion
from fleetsight.proto.messages import Pose, Transform
from fleetsight.tracker.deepsort.observation import (
    UNRELIABLE_YAW_STD_RAD,
    InvalidObservation,
    Observation,
)
from fleetsight.tracker.deepsort.settings import DeepSortSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker

_COVARIANCE = np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-3]).tolist()


def _pose(x: float, yaw: float, flags: list[str], covariance=_COVARIANCE) -> Pose:
    world = Transform(translation_m=[x, 0.0, 0.0], rotation_xyzw=quaternion_from_yaw(yaw))
    return Pose(
        detection_index=0,
        class_id=0,
        class_name="robot",
        score=0.9,
        camera=world,
        world=world,
        covariance=covariance,
        flags=flags,
    )


def test_an_unreliable_pose_keeps_its_position_noise_and_loses_its_yaw():
    reliable = Observation.from_pose(_pose(1.0, 0.3, ["ground_plane_prior"]))
    flagged = Observation.from_pose(_pose(1.0, 0.3, ["ground_plane_prior", "unreliable"]))
    np.testing.assert_allclose(flagged.measurement, reliable.measurement)
    assert reliable.measurement_std is not None and flagged.measurement_std is not None
    np.testing.assert_allclose(
        flagged.measurement_std[[0, 1, 3]], reliable.measurement_std[[0, 1, 3]]
    )
    assert reliable.measurement_std[2] == pytest.approx(math.sqrt(1e-3))
    assert flagged.measurement_std[2] == UNRELIABLE_YAW_STD_RAD


def test_an_unreliable_pose_without_covariance_is_refused():
    with pytest.raises(InvalidObservation) as refusal:
        Observation.from_pose(_pose(1.0, 0.0, ["unreliable"], covariance=None))
    assert refusal.value.reason == "unreliable_pose"


def test_the_tracker_keeps_its_heading_through_a_flagged_turned_solve():
    # A robot driving along x at 0.3 m/s facing yaw 0.2; one frame's solve reads it turned by
    # 40 degrees and is flagged: the track takes the position (matched, updated this frame) but its
    # heading must not move. The same solve unflagged does move it (the check can fail).
    def heading_after(flags: list[str]) -> float:
        tracker = DeepSortTracker(DeepSortSettings(state_space="world", n_init=1))
        for frame in range(10):
            tracker.update([Observation.from_pose(_pose(0.01 * frame, 0.2, []))], 1 / 30)
        turned = 0.2 + math.radians(40.0)
        tracks = tracker.update([Observation.from_pose(_pose(0.10, turned, flags))], 1 / 30)
        (track,) = tracks
        assert track.pose is not None and track.time_since_update == 0
        return yaw_from_quaternion(track.pose.rotation_xyzw)

    assert heading_after(["unreliable"]) == pytest.approx(0.2, abs=1e-3)
    assert abs(heading_after([]) - 0.2) > math.radians(5.0)


def test_a_flagged_back_to_front_solve_keeps_the_track_and_its_heading():
    # The case the flag exists for: a mirror-symmetric robot read back to front (yaw + 180°).
    # Its yaw is outside the proximity stage's heading gate, but the cascade gates on the
    # Mahalanobis distance, where the flagged yaw weighs nothing: same track, same heading.
    tracker = DeepSortTracker(DeepSortSettings(state_space="world", n_init=1))
    for frame in range(10):
        (track,) = tracker.update([Observation.from_pose(_pose(0.01 * frame, 0.2, []))], 1 / 30)
    flipped = Observation.from_pose(_pose(0.10, 0.2 + math.pi, ["unreliable"]))
    (after,) = tracker.update([flipped], 1 / 30)
    assert after.track_id == track.track_id and after.time_since_update == 0
    assert after.pose is not None
    assert yaw_from_quaternion(after.pose.rotation_xyzw) == pytest.approx(0.2, abs=1e-3)
