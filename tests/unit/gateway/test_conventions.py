"""Coordinate conventions at the gateway, against hand-worked cases."""

import math

import numpy as np
import pytest

from fleetsight.common.geometry import quaternion_from_yaw, rotation_from_quaternion
from fleetsight.gateway.conventions import Convention

NORTH_FACING = {"translation_m": [1.0, 2.0, 3.0], "rotation_xyzw": quaternion_from_yaw(math.pi / 2)}


def track(pose=NORTH_FACING, yaw_rate=1.0):
    return {
        "track_id": 1,
        "pose": pose,
        "velocity": {"linear_mps": [0.1, 0.2, 0.0], "angular_radps": [0, 0, yaw_rate]},
        "covariance": None,
    }


def test_native_is_untouched():
    message = {"tracks": [track()]}
    assert Convention().apply(message) is message


def test_ned():
    converted = Convention(frame="ned").apply_track(track())
    assert converted["pose"]["translation_m"] == pytest.approx([2.0, 1.0, -3.0])
    rotation = rotation_from_quaternion(converted["pose"]["rotation_xyzw"])
    # Facing ENU north is NED yaw 0: the body's forward axis is NED x.
    assert rotation[:, 0] == pytest.approx([1.0, 0.0, 0.0], abs=1e-9)
    assert rotation[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)  # body down is world down
    assert converted["velocity"]["linear_mps"] == pytest.approx([0.2, 0.1, 0.0])
    assert converted["velocity"]["angular_radps"] == pytest.approx([0, 0, -1.0])  # a left turn


def test_unity():
    converted = Convention(frame="unity").apply_track(track())
    assert converted["pose"]["translation_m"] == pytest.approx([-2.0, 3.0, 1.0])
    rotation = rotation_from_quaternion(converted["pose"]["rotation_xyzw"])
    # Unity's forward is +z; facing ROS +y (left of the world x axis) is Unity -x.
    assert rotation @ np.array([0.0, 0.0, 1.0]) == pytest.approx([-1.0, 0.0, 0.0], abs=1e-9)
    assert rotation @ np.array([0.0, 1.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-9)
    assert converted["velocity"]["angular_radps"] == pytest.approx([0, -1.0, 0])


def test_units_and_quaternion_order():
    converted = Convention(quaternion="wxyz", units="mm").apply_track(track())
    pose = converted["pose"]
    assert pose["translation_mm"] == pytest.approx([1000.0, 2000.0, 3000.0])
    s = math.sin(math.pi / 4)
    assert pose["rotation_wxyz"] == pytest.approx([s, 0.0, 0.0, s])
    assert converted["velocity"]["linear_mmps"] == pytest.approx([100.0, 200.0, 0.0])


def test_covariance_scales_with_units_and_turns_with_the_frame():
    covariance = np.diag([1.0, 4.0, 9.0, 0.1, 0.2, 0.3]).tolist()
    converted = Convention(frame="ned", units="mm").apply_track(
        {**track(), "covariance": covariance}
    )
    assert np.diag(converted["covariance"]) == pytest.approx([4e6, 1e6, 9e6, 0.2, 0.1, 0.3])


def test_pose_sets_keep_camera_axes_and_say_their_convention():
    pose = {"camera": NORTH_FACING, "world": NORTH_FACING, "covariance": None}
    converted = Convention(frame="ned").apply({"poses": [pose]})
    assert converted["poses"][0]["camera"]["translation_m"] == [1.0, 2.0, 3.0]
    assert converted["poses"][0]["world"]["translation_m"] == pytest.approx([2.0, 1.0, -3.0])
    assert converted["convention"] == {"frame": "ned", "quaternion": "xyzw", "units": "m"}
